"""Import DICOM / video / PNG recordings and annotations: python scripts/import_data.py src=PATH format=dicom out=DIR"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("import_data", "advseg.cli.import_data:import_data")
