"""System identification of the MPC's prediction model from traces (issue 27, docs/identify.md).

records: traces and car logs read into Records; manoeuvres: excitation manoeuvres on either
plant; fit: the output-error fit; model_file: the model.yaml the MPCs load; report: the report;
command: the `identify` subcommand.
"""
