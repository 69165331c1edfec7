"""dynid's typed library: robot models, dynamics, logs, identification.

Nothing here prints, exits or touches click; errors are `DynidError` subclasses
(see `dynid.pipeline.errors`) and the CLI in `dynid.cli` turns them into exit codes.
"""
