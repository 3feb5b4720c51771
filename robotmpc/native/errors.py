"""The errors of generated code: missing, stale, damaged or foreign builds."""


class GeneratedCodeError(RuntimeError):
    """The compiled code is missing, stale, or does not match what was asked."""


class NotBuiltError(GeneratedCodeError):
    """No build at all for what was asked (no manifest, or no entry for these
    parameters): nothing stale was found, only nothing. The C backend of a
    controller runs the Python pipeline then (with a RuntimeWarning); a
    stale, edited or foreign build is always refused."""


class UnusableFileError(GeneratedCodeError):
    """A file of the build is in a state a rebuild could not repair either (a
    directory or another non-file in its place, or not readable by this
    user): refused under every build policy, for a person to fix."""


class DamagedManifestError(GeneratedCodeError):
    """manifest.json is not a manifest this version reads (invalid or
    truncated JSON, another schema, not a mapping of entries). ``build="auto"``
    and ``robotmpc codegen`` set it aside (``manifest.json.damaged``) and
    rebuild."""


class MissingSymbolError(GeneratedCodeError, AttributeError):
    """A loaded library lacks a symbol asked for (an AttributeError too, so
    ``hasattr`` and ``getattr(lib, name, default)`` keep working)."""
