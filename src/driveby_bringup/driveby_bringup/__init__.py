"""Launch and parameter files of the drive-by graph; the local process-graph launcher."""
