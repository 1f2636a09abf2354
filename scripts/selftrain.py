"""Self-training on an unlabelled recording: python scripts/selftrain.py ckpt_path=CKPT frames=DIR paths.output_dir=OUT"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("selftrain", "advseg.selftrain:selftrain")
