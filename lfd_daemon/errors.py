"""Error kinds. The CLI maps `LfdError` subclasses to exit status 2 with one line, except
`DeviceError`: status 69 (sysexits' EX_UNAVAILABLE), so that a service whose unit refuses to
restart on 2 (a configuration error) still retries a camera that is plugged in later."""

EXIT_UNAVAILABLE = 69


class LfdError(Exception):
    """Anything wrong with what the user gave us: reported in one line, exit status 2."""


class ConfigError(LfdError):
    """A wrong configuration file, key or value."""


class InputError(LfdError):
    """A missing, unreadable, corrupt or unsupported input (file, recording, message)."""


class DeviceError(LfdError):
    """A camera, microphone, port or peer that cannot be had now: one line, exit status 69."""


class ProtocolError(LfdError):
    """A malformed message on the wire."""


class StageError(Exception):
    """A stage of the live daemon failed after startup: exit status 1, one line naming it."""

    def __init__(self, stage: str, cause: BaseException) -> None:
        super().__init__(f"stage {stage} failed: {type(cause).__name__}: {cause}")
        self.stage = stage
        self.cause = cause
