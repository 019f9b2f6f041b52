class InstanceError(Exception):
    """Bad user input: names the file, the field and the reason; the CLI prints it as one line, exit 2."""
    def __init__(self, file, field, reason):
        self.file, self.field, self.reason = str(file), str(field), str(reason)
        super().__init__(f"{self.file}: {self.field}: {self.reason}")


class SolverError(Exception):
    """A solver could not run (missing backend, bad option); the CLI prints it as one line, exit 2."""
