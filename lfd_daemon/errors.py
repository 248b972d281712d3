"""Error kinds. The CLI maps `LfdError` subclasses to exit status 2 with one line."""


class LfdError(Exception):
    """Anything wrong with what the user gave us: reported in one line, exit status 2."""


class ConfigError(LfdError):
    """A wrong configuration file, key or value."""


class InputError(LfdError):
    """A missing, unreadable, corrupt or unsupported input (file, recording, message)."""


class DeviceError(LfdError):
    """A camera, microphone or other device that cannot be opened."""


class ProtocolError(LfdError):
    """A malformed message on the wire."""


class StageError(Exception):
    """A stage of the live daemon failed after startup: exit status 1, one line naming it."""

    def __init__(self, stage: str, cause: BaseException) -> None:
        super().__init__(f"stage {stage} failed: {type(cause).__name__}: {cause}")
        self.stage = stage
        self.cause = cause
