"""System identification of the MPC's prediction model from traces (issue 27, docs/identify.md).

records: traces and car logs read into Records; manoeuvres: excitation manoeuvres on either
plant; fit: the output-error fit; report: the report; command: the `identify` subcommand. The
model.yaml it writes, which the MPCs load, is read and written by rcvsim.inputs.model_file.
"""
