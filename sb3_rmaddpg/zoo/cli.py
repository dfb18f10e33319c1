"""The zoo's command lines: one help layout, and argument types that refuse a bad value at parse time,
naming the option, the value and what is allowed, before any env, study or trial exists."""

import argparse
import ast
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

import torch as th
import yaml

from sb3_rmaddpg.envs import ENV_ID
from sb3_rmaddpg.zoo.utils import (
    ALGOS,
    EnvWrapperError,
    check_env,
    check_hyperparams,
    read_hyperparams,
    resolve_env,
    safe_url,
)

#: Highest ``--seed``: trial seeds count up from it, and NumPy takes seeds below 2**32.
MAX_SEED = 2**31 - 1


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The description and examples as written, and each option's default after its help, where it
    has one worth saying (not for flags, nor ``None`` defaults, whose help says what happens)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        worth_saying = action.option_strings and not (default is None or default is False or default == {})
        worth_saying = worth_saying and default is not argparse.SUPPRESS
        if worth_saying and "%(default)" not in text:
            shown = " ".join(map(str, default)) if isinstance(default, list) else "%(default)s"
            text += f" (default: {shown})"
        return text


#: Usage line of the commands with :func:`add_run_args` (argparse's own lists all 30 options).
RUN_USAGE = "%(prog)s [--algo ALGO] [--env ENV] [--env-kwargs KEY:VALUE ...] [options]"


def make_parser(
    module: str, script: str, description: str, epilog: str = "", usage: str | None = RUN_USAGE
) -> argparse.ArgumentParser:
    """A parser named as the user ran it: the console script ``script``, or ``python -m <module>``
    (also through the repository's ``zoo/`` shim)."""
    run_as = Path(sys.argv[0]).name
    if run_as != script:
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        main = spec.name if spec is not None and spec.name.split(".")[-1] == module.split(".")[-1] else module
        run_as = f"python -m {main}"
    return argparse.ArgumentParser(
        prog=run_as,
        usage=usage,
        description=description,
        epilog=epilog,
        formatter_class=HelpFormatter,
    )


def integer(minimum: int, maximum: int | None = None, also: tuple[int, ...] = ()) -> Callable[[str], int]:
    """An argparse type: an integer in ``[minimum, maximum]`` (or one of ``also``)."""
    allowed = f"an integer >= {minimum}" if maximum is None else f"an integer in [{minimum}, {maximum}]"
    allowed += "".join(f" or {value}" for value in also)

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer; expected {allowed}") from None
        if value not in also and (value < minimum or (maximum is not None and value > maximum)):
            raise argparse.ArgumentTypeError(f"{value} is out of range; expected {allowed}")
        return value

    return parse


def device(text: str) -> str:
    """An argparse type: ``auto`` or a torch device (``cpu``, ``cuda``, ``cuda:1``)."""
    if text != "auto":
        try:
            th.device(text)
        except RuntimeError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a torch device; expected 'auto', 'cpu', 'cuda' or 'cuda:N'"
            ) from None
    return text


def folder(text: str) -> Path:
    """An argparse type: a folder to write into (made when missing), not an existing file."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a file; expected a folder (made if missing)")
    return path


def conf_file(text: str) -> Path:
    """An argparse type: a readable YAML mapping of entries, as ``hyperparams/<algo>.yml``."""
    path = Path(text)
    try:
        entries = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        reason = " ".join(str(error).split())  # YAML's messages span lines, with a caret under the spot
        raise argparse.ArgumentTypeError(f"{text!r} cannot be read as YAML: {reason}") from None
    if not isinstance(entries, dict):
        raise argparse.ArgumentTypeError(f"{text!r} holds no entries; expected a mapping of env -> values")
    return path


def non_empty(text: str) -> str:
    """An argparse type: any text but the empty one."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty; expected a name")
    return text


def storage(text: str) -> str:
    """An argparse type: a journal file path, or an SQLAlchemy URL whose dialect and driver are
    installed (whether the server answers is known only when the study is opened)."""
    if "://" not in text:
        if Path(text).is_dir():
            raise argparse.ArgumentTypeError(f"{text!r} is a folder; expected a journal file or a URL")
        return text
    try:
        from sqlalchemy.engine import make_url
        from sqlalchemy.exc import ArgumentError, NoSuchModuleError
    except ImportError:
        raise argparse.ArgumentTypeError(f"{text!r} needs SQLAlchemy: pip install sqlalchemy") from None
    try:
        url = make_url(text)
    except ArgumentError:
        raise argparse.ArgumentTypeError(
            f"{safe_url(text)!r} is not an SQLAlchemy URL; expected e.g. sqlite:///study.db or "
            "postgresql+psycopg://user@host/db, or a journal file path"
        ) from None
    try:
        url.get_dialect().import_dbapi()
    except NoSuchModuleError:
        raise argparse.ArgumentTypeError(
            f"{safe_url(text)!r}: SQLAlchemy has no database {url.drivername!r}; expected e.g. sqlite, "
            "postgresql+psycopg, mysql+pymysql"
        ) from None
    except ImportError as error:
        raise argparse.ArgumentTypeError(
            f"{safe_url(text)!r}: the driver for {url.drivername!r} is not installed ({error})"
        ) from None
    return text


def parse_value(text: str) -> Any:
    """A Python literal (``20``, ``1e-3``, ``None``, ``[64, 64]``, ``{'a': 1}``), else the text itself.

    Unlike rl-zoo's ``eval``, bare words stay strings (``observability:partial``), and nothing is executed.
    """
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


class StoreDict(argparse.Action):
    """``--opt key:value key2:value2`` into ``{"key": value, ...}``, as rl-zoo's ``StoreDict``."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        pairs = {}
        for item in values or []:
            key, sep, value = str(item).partition(":")
            if not sep or not key:
                parser.error(f"argument {option_string}: expected key:value pairs, got {item!r}")
            pairs[key] = parse_value(value)
        setattr(namespace, self.dest, pairs)


def add_run_args(parser: argparse.ArgumentParser) -> None:
    """The options ``tune`` and ``train`` share: which algorithm, env, values, seed and device."""
    parser.add_argument("--algo", choices=sorted(ALGOS), default="rmaddpg", help="the algorithm")
    parser.add_argument(
        "--env",
        type=non_empty,
        default=ENV_ID,
        help="a multi-agent env: a registered Gymnasium id, a PettingZoo module with parallel_env "
        "(mpe2.simple_spread_v4), or module:callable returning an env",
    )
    parser.add_argument(
        "--env-kwargs",
        nargs="*",
        action=StoreDict,
        default={},
        metavar="KEY:VALUE",
        help="key:value ... passed to the env",
    )
    parser.add_argument(
        "--conf-file",
        type=conf_file,
        default=None,
        help="hyperparameter file (default: the installed hyperparams/<algo>.yml); its entry for --env, "
        "or its 'default' entry, is the base of the run",
    )
    parser.add_argument(
        "--hyperparams",
        nargs="*",
        action=StoreDict,
        default={},
        metavar="KEY:VALUE",
        help="key:value ... over the file's entry",
    )
    parser.add_argument("--seed", type=integer(0, MAX_SEED), default=0, help="random seed")
    parser.add_argument("--device", type=device, default="auto", help="torch device")
    parser.add_argument(
        "--num-threads", type=integer(1), default=None, help="torch threads per process (default: torch's)"
    )


def finish_run_args(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Check what only the env and the file can say, and add to ``args``: ``env`` becomes a
    :class:`~sb3_rmaddpg.zoo.utils.ZooEnv` (inside the wrappers of ``env_wrapper``, which stays in
    ``base`` as the run's record), ``base`` the file's entry with ``--hyperparams`` over it, ``entry`` the
    entry's key and ``metrics`` the env's numeric info keys.

    :raises SystemExit: through ``parser.error``, naming the option at fault
    """

    def refuse(error: ValueError, source: str) -> NoReturn:
        """A bad value of ``--hyperparams`` (an argument), or of the entry: ``--conf-file``'s, or the
        installed file's (no argument to name)."""
        if source == "--hyperparams":
            parser.error(f"argument {error}")  # messages that start with the option at fault
        parser.error(f"argument --conf-file: {error}" if args.conf_file else str(error))

    try:
        args.env = resolve_env(args.env)
    except ValueError as error:
        parser.error(f"argument --env: {error}")
    try:
        check_hyperparams(args.algo, args.hyperparams, "--hyperparams")
    except ValueError as error:
        refuse(error, "--hyperparams")
    try:
        base, args.entry = read_hyperparams(args.algo, args.env.name, args.conf_file)
        check_hyperparams(args.algo, base, f"entry {args.entry!r}")
    except ValueError as error:
        refuse(error, "entry")
    args.base = {**base, **args.hyperparams}
    # the entry's env_kwargs (or --hyperparams env_kwargs:{...}) under --env-kwargs, as in rl-zoo
    args.env_kwargs = {**args.base.pop("env_kwargs", {}), **args.env_kwargs}
    wrapper_source = "--hyperparams" if "env_wrapper" in args.hyperparams else f"entry {args.entry!r}"
    try:
        args.env = args.env.with_wrappers(args.base.get("env_wrapper"), wrapper_source)
        args.metrics = check_env(args.env, args.env_kwargs, wrapper_source)
    except EnvWrapperError as error:
        refuse(error, wrapper_source)
    except ValueError as error:
        parser.error(f"argument {error}")
