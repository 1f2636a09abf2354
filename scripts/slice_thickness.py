"""Slice-thickness study (paper Fig. 4f): python scripts/slice_thickness.py [beam_width_mm=[1.2,2.5]] paths.output_dir=DIR"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("slice_thickness")
