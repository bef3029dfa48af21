# pistontribo_ros parameters: Formula 1 V10 (2.997 L, 10 cylinders) piston of the seed paper
# ("Investigation of Reciprocating Conformal Contact of Piston Skirt and Ring-pack to Cylinder
# Liner Under Transient Condition", shared/seed/000_4fb5712008e5258f.txt).
#
# ROS 2 params-file form: every node of the suite takes this file with
#   ros2 run pistontribo_ros <node> --ros-args --params-file config/f1_v10.yaml
# SI units everywhere; the unit is in each key's name; degrees only in *_deg keys.
# "paper" = stated in the seed paper; "refs" = shared/references.md (public figures);
# "choice" = no published figure found, value chosen and reasoned here.
/**:
  ros__parameters:
    engine:
      crank_radius_m: 0.02214        # paper (sec. 2.1)
      conrod_length_m: 0.105         # paper (sec. 2.1)
      pin_offset_m: 1.0e-5           # C_p = 10 um towards the major thrust side (paper, sec. 4)
      speed_rpm: 18000.0             # refs: BMW F1 V10 rev limit 18,000 rpm (2001); gives the
                                     # paper's ~1.9 m/s sliding speed ~2 deg after TDC
      kinematics_order: 8            # eq. 13 up to and including the 8th engine order (paper)
      cylinder_bore_m: 0.095065      # = piston diameter + 2 x radial clearance (paper)
    piston:
      diameter_m: 0.09495            # maximum piston diameter (paper)
      radial_clearance_m: 5.75e-5    # minimum cold radial clearance 57.5 um (paper)
      length_m: 0.033                # p_l: skirt incl. oil grooves and ring lands, 33 mm (paper)
      pin_from_top_m: 0.018          # a: top of p_l to pin centre. choice: F1 compression height
                                     # ~18-20 mm for a 95 mm bore (no published figure; refs)
      cg_from_top_m: 0.014           # b: top of p_l to piston CG, 4 mm above the pin (choice:
                                     # crown-heavy short F1 piston)
      cg_offset_m: 0.0               # C_g: lateral CG offset from the pin (choice: symmetric)
      mass_kg: 0.25                  # m_p piston (choice: refs give 150 g for a 67 mm motorcycle
                                     # piston; scaled to a 95 mm bore, ~0.25 kg)
      pin_mass_kg: 0.07              # m_g gudgeon pin (choice: hollow steel pin ~20 x 60 mm)
      inertia_kg_m2: 2.5e-4          # I_p about the CG (choice: diesel template of refs,
                                     # I/(m R^2) = 0.71, scaled: 0.25 kg x 47.5 mm^2 x 0.45)
    skirt:
      bearing_length_m: 0.022        # skirt proper from its bottom edge (choice: the rest of the
                                     # paper's 33 mm is lands and grooves, paper fig. 2)
      barrel_radius_m: 1000.0        # R_x, paper: "typically in the range 500-3000 m"
      barrel_centre_from_bottom_m: 0.011  # m of eq. 17: crown at mid-skirt (choice)
      top_relief_depth_m: 8.0e-5     # 80 um relief at the top (paper, sec. 4)
      top_relief_length_m: 0.004     # choice: relief radius over the top 4 mm
      bottom_chamfer_depth_m: 4.6e-5 # 46 um chamfer at the bottom (paper, sec. 4)
      bottom_chamfer_length_m: 0.002 # choice: linear chamfer over the bottom 2 mm
      ovality_m: 2.5e-5              # radial gap increase at +-90 deg from the thrust axis
                                     # (choice; paper: "the piston profile ... is oval")
      land_recess_m: 1.5e-4          # lands/grooves above the skirt stand 150 um back (choice)
      arc_deg: 180.0                 # each side spans half the circumference (paper: 180 of 360)
    rings:
      model: floating                # floating: ring load balanced by its tension + gas behind it;
                                     # lumped: the paper's whole-side reaction on the piston
      lands_vented: false            # false (the paper's domain): one continuous, fully flooded
                                     # film over the side; the closed land between the rings then
                                     # builds ~2-3 MPa near TDC and maximum combustion, counted in
                                     # the skirt-side reaction. true: lands and grooves held at
                                     # ambient pressure, three separate contacts (physically closer,
                                     # but each solve takes 10-15 Newton iterations instead of 1-3:
                                     # the ring's offset step overshoots at the land/face step)
      compression:
        centre_from_bottom_m: 0.0295 # choice: top ring 3.5 mm below the top of p_l
        width_m: 0.001               # refs: narrow race rings, 1.0 mm pack (Tomanik & Ferrarese)
        crown_height_m: 1.0e-5       # refs: barrel crown height ~10 um
        elastic_pressure_Pa: 2.0e5   # refs: p_e = g E d^3/(36 pi r^4); ~0.2 MPa typical top ring
        gas_pressure_factor: 1.0     # full cylinder pressure behind the top ring (choice)
      oil_control:
        centre_from_bottom_m: 0.0255 # choice: 3.5 mm above the skirt top
        width_m: 0.0016              # choice: two rails modelled as one 1.6 mm face
        crown_height_m: 5.0e-6       # choice: flatter rails
        elastic_pressure_Pa: 1.0e6   # choice: oil rings have high unit pressure (~1 MPa)
        gas_pressure_factor: 0.0     # no gas load behind the oil ring
    lubricant:
      viscosity_Pa_s: 0.0099         # refs: SAE 5W-40 fit mu = 6e-5 exp(1285/(T-141.5)) at 120 C
      density_kg_m3: 792.8           # refs: 804.5/(1 + 7.335e-4 (T - 373.15)) at 120 C
      roelands_z: 0.6                # refs: Roelands pressure-viscosity index Z ~ 0.6-0.7
      piezoviscous: true             # Roelands, eq. 19 (published form with Z)
      compressible: true             # Dowson-Higginson, eq. 20 (published form, p in Pa)
    elastic:
      enabled: true
      piston_modulus_Pa: 7.2e10      # refs: aluminium piston alloys 70-79 GPa
      piston_poisson: 0.33           # refs
      liner_modulus_Pa: 7.2e10       # refs: Nikasil-coated aluminium liner; coating modulus not
                                     # published, aluminium substrate used (choice)
      liner_poisson: 0.33
    asperity:                        # Greenwood-Tripp contact of the skirt (the paper has none;
                                     # without it the flat skirt's top edge reaches the liner
                                     # late in the power stroke and no cycle can be completed)
      enabled: true
      composite_roughness_m: 2.0e-7  # refs: composite RMS roughness 0.1-0.2 um (seed paper); upper
                                     # value for the rougher skirt (choice)
      eta_beta_sigma: 0.04           # Greenwood & Tripp (1970) roughness parameter, usual value
      sigma_over_beta: 0.001         # Greenwood & Tripp (1970), usual value
      boundary_friction_coefficient: 0.1  # choice: boundary friction of lubricated Al/Nikasil
      film_floor_m: 2.0e-8           # choice: film the Reynolds equation sees where the rigid skirt
                                     # film would close (0.1 sigma); the asperities carry the load
    gas:
      source: model                  # 'model' or a CSV trace path (crank_angle_deg, pressure_Pa)
      peak_pressure_Pa: 1.2e7        # 12 MPa peak (paper)
      peak_angle_deg: 11.0           # at 11 deg ATDC (paper)
      compression_ratio: 13.0        # choice: F1 V10 circa 2000-2005, ~13:1
      intake_pressure_Pa: 1.0e5      # naturally aspirated
      exhaust_pressure_Pa: 1.1e5     # choice
      polytropic_index: 1.32         # choice: typical compression/expansion exponent
      wiebe_a: 5.0                   # Wiebe efficiency parameter (Heywood)
      wiebe_m: 2.0                   # Wiebe form factor (Heywood)
      combustion_duration_deg: 45.0  # choice: fast-burn race engine
      exhaust_valve_open_deg: 130.0  # choice, ATDC firing
      intake_valve_close_deg: -140.0 # choice, before firing TDC
    solver:
      mesh_nx: 225                   # axial nodes per side (paper mesh: 1800; choice: dx = 147 um,
                                     # 7 nodes across the 1 mm top ring; `make run` -60..90 deg
                                     # at 1 deg in < 3 min on 2 cores; --mesh 1800x180 for the paper)
      mesh_ny: 23                    # circumferential nodes per side (paper mesh: 180)
      pressure_tol: 1.0e-3           # eq. 24, relative pressure change (the paper prints 0.1;
                                     # read as 0.1 %)
      residual_tol: 1.0e-2           # scaled Reynolds residual and each ring's relative load-
                                     # balance error: 1 %, as eq. 22 for the dynamics (choice:
                                     # 1e-4 / 1e-3 took 168 s against 111 s for the 900x90
                                     # -3..11 deg window, fewer exchanges but dearer solves)
      max_iterations: 100
      ein_radius: 2                  # near-field half width of the EIN Jacobian, nodes
      ambient_pressure_Pa: 0.0       # gauge pressure on the open edges (Reynolds BC)
    dynamics:
      newmark_gamma: 0.5             # Newmark-beta, linear acceleration method (paper, sec. 3)
      newmark_beta: 0.16666666666666666
      accel_tol: 0.01                # eq. 22: 1 %
      accel_floor_m_s2: 1.0          # absolute floor so eq. 22 is defined when an accel ~ 0
      max_iterations: 50
      newton_step_limit_m: 5.0e-7    # choice: one Newton step of eq. 22 moves e_t, e_b by at most
                                     # 0.5 um (~1 % of the clearance; a 2 deg step at the paper
                                     # mesh moves the piston ~1.6 um, a converging correction
                                     # 0.01-0.05 um): a Broyden Jacobian made near-singular by
                                     # the reactions' solve tolerance sent one paper-mesh trial
                                     # 15-18 um away, and its solve to the iteration cap
    simulation:
      start_deg: -60.0               # window start, deg from firing TDC
      end_deg: 90.0
      step_deg: 1.0
      warmup: true                   # bring the piston to its periodic state first
      warmup_max_cycles: 8
      warmup_tol_m: 5.0e-7           # cycle-to-cycle change of e_t, e_b below 0.5 um (choice: 0.5 %
                                     # of e ~ 100 um; 2 cycles at the default, the next one
                                     # changes e by 0.004 um)
      warmup_mesh_nx: 120
      warmup_mesh_ny: 12
      warmup_step_deg: 4.0           # choice: the periodic state, not the recorded window
      lead_in_steps: 6               # choice: the last 6 warm-up steps (24 deg) before the window
                                     # start are solved again on the window mesh with the warm-up's
                                     # piston motion, so the first step has its squeeze history (the
                                     # rings' film) instead of a steady solve; 0: steady first solve.
                                     # Extended back by a step or two when its first state (solved
                                     # steady) would be within 10 % of the mean piston speed of TDC/BDC.
                                     # Measured at 225x23 from -3 deg (top ring / oil ring film at
                                     # -3 deg): 0 steps 0.192 / 2.59 um, 3: 0.975 / 5.12, 6: 0.973 /
                                     # 5.58, 10: 0.970 / 5.75, 15: 0.969 / 5.85 (the oil ring
                                     # remembers its start longest); at 1800x180 a lead-in step
                                     # costs about one solve per side (~15-20 s)
