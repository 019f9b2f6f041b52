class InstanceError(Exception):
    """Bad user input: names the file, the field and the reason; the CLI prints it as one line, exit 2."""
    def __init__(self, file, field, reason):
        self.file, self.field, self.reason = str(file), str(field), str(reason)
        super().__init__(f"{self.file}: {self.field}: {self.reason}")


class SolverError(Exception):
    """A planner could not run (missing backend, bad option): `FILE: FIELD: reason` like InstanceError,
    here the planner or flag, the option and the reason; the CLI prints it as one line, exit 2."""

    def __init__(self, reason, field="options", file="solver"):
        self.file, self.field, self.reason = str(file), str(field), str(reason)
        super().__init__(reason, field, file)

    def __str__(self) -> str:
        return f"{self.file}: {self.field}: {self.reason}"
