"""Rows of docs/paper_comparison.md from a run's `pistontribo inspect` time series.

Usage: python docs/paper_comparison/extract.py RUN_DIR/inspect [ANGLE_DEG ...]
"""
import csv
import sys


def rows(path, angles):
    with open(path) as f:
        data = list(csv.DictReader(f))
    for a in angles:
        r = min(data, key=lambda d: abs(float(d["crank_angle_deg"]) - a))
        g = lambda k: float(r[k])  # noqa: E731
        yield {
            # (-60 deg + 60 steps of 1 deg lands at 6.6e-14 deg)
            "deg": round(g("crank_angle_deg"), 9) + 0.0, "x_dot_m_s": g("x_dot_m_s"),
            "p_gas_MPa": g("gas_pressure_Pa") / 1e6,
            "tilt_mrad": g("tilt_rad") * 1e3, "e_t_um": g("e_t_m") * 1e6, "e_b_um": g("e_b_m") * 1e6,
            "major_load_kN": g("major_load_N") / 1e3, "major_skirt_load_kN": g("major_skirt_load_N") / 1e3,
            "major_skirt_peak_MPa": g("major_skirt_peak_pressure_Pa") / 1e6,
            "major_skirt_film_um": g("major_skirt_min_film_m") * 1e6,
            "major_oil_ring_film_um": g("major_oil_ring_min_film_m") * 1e6,
            "major_top_ring_film_um": g("major_compression_ring_min_film_m") * 1e6,
            "major_top_ring_peak_MPa": g("major_compression_ring_peak_pressure_Pa") / 1e6,
            "minor_load_kN": g("minor_load_N") / 1e3, "minor_skirt_film_um": g("minor_skirt_min_film_m") * 1e6,
        }


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    angles = [float(a) for a in argv[1:]] or [0.0, 2.0, 11.0]
    out = list(rows(argv[0] + "/timeseries.csv", angles))
    keys = list(out[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in out:
        print("| " + " | ".join(f"{r[k]:.3g}" for k in keys) + " |")


if __name__ == "__main__":
    main()
