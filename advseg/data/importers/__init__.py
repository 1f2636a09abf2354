"""Import recordings (DICOM, video, PNG folders) and labelling-tool annotations into the dataset format."""
