"""Reading TOML files: parameter files (``--config``), experiments and sensitivity designs."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from model.errors import InputError
from model.parameters import Parameters, unknown_name_message


class ConfigError(InputError):
    """A configuration file or option that cannot be used."""


def read_toml(path: Path, source: str) -> dict:
    """A TOML file's tables (an experiment or a sensitivity design); ``source`` names it in errors."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{source}: not found") from None
    except (IsADirectoryError, UnicodeDecodeError):
        raise ConfigError(f"{source}: not a TOML text file") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{source}: not valid TOML ({err})") from None
    except OSError as err:
        raise ConfigError(f"{source}: cannot be read ({err.strerror})") from None


def read_parameter_file(path: str | Path) -> dict[str, Any]:
    """Parameter values from a TOML file: top-level ``name = value`` pairs, or a ``[parameters]``
    table. Names are checked here; values when the ``Parameters`` are built."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file {path}: not found") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {path}: is a folder, not a TOML file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"config file {path}: not a text (UTF-8) file") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config file {path}: not valid TOML ({err})") from None
    except OSError as err:
        raise ConfigError(f"config file {path}: cannot be read ({err.strerror})") from None
    if "parameters" in data:
        extra = sorted(set(data) - {"parameters"})
        if extra:
            raise ConfigError(f"config file {path}: unexpected key '{extra[0]}' beside "
                              "[parameters]; put every parameter inside [parameters]")
        data = data["parameters"]
        if not isinstance(data, dict):
            raise ConfigError(f"config file {path}: 'parameters' must be a table")
    names = set(Parameters.names())
    for name, value in data.items():
        if name not in names:
            raise ConfigError(f"config file {path}: {unknown_name_message(name)}")
        if isinstance(value, (dict, list)):
            raise ConfigError(f"config file {path}: parameter '{name}' must be a single value, "
                              f"not a {'table' if isinstance(value, dict) else 'list'}")
    return dict(data)

