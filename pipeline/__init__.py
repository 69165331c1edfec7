"""dynid's typed library: robot models, dynamics, logs, identification.

Nothing here prints, exits or touches click; errors are `DynidError` subclasses
(see `dynid.pipeline.errors`) and the CLI in `dynid.cli` turns them into exit codes.

The sub-packages, in import order (each imports only those before it): `common`, `model`,
`dynamics` and `logs`, `signal`, `estimation`, `report` and `sim`, `stages` (the file-to-file
stages the commands call). docs/architecture.md in the repository maps what each owns and the
records that flow between the stages (Log, IngestRecord, States, DifferentiationRecord, Stack,
BaseParameters, Estimate, ModelFile).
"""
