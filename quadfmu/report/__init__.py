"""What is shown of a flight: the paper's report (report), the run figures (plots) and the
calibration of the paper set against the paper's figures (calibration). The top floor of the
library, under the CLI: it flies the FMU through quadfmu.fmu and reads quadfmu.model."""
