"""One module of a zenoh system, run by hand in this process — on another host, say:
``selfmotion module arm EXPERIMENT.toml --connect tcp/HOST:PORT --system-id ID``.

The launcher (``selfmotion run EXPERIMENT.toml --processes --transport zenoh --remote arm
--system-id ID``) does not start the module; it waits for it to get ready like the others
and supervises it through its heartbeat.  The module needs what the launcher's modules get
from their parent: the experiment (the same file: checked through the control record's
:func:`~.options.config_digest`), the run's system id and a locator to connect to; it asks the
launcher for the runtime options (rates, watchdog periods; its own transport settings kept).
It has no parent to watch: it ends on the launcher's stop request, SIGTERM, or its last tick.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from ..errors import OptionsError, RuntimeSystemError
from ..experiment_file import ExperimentSpec
from .layout import MODULES
from .modules import module_main
from .options import ModuleConfig, RuntimeOptions


def run_module_here(
    spec: ExperimentSpec, module: str, options: RuntimeOptions, out_dir: str | Path = "."
) -> None:
    """Run ``module`` of the zenoh system ``options.system_id`` in this process, connecting to
    ``options.zenoh_connect`` (module docstring); the launcher's runtime options replace
    ``options``' other fields.  Raises :class:`OptionsError` for options that name no zenoh
    system to join, :class:`RuntimeSystemError` if no launcher answers within
    ``startup_timeout_s``; what the module raises otherwise."""
    from .zenoh_transport import ZenohEndpoint

    if module not in MODULES:
        raise OptionsError(f"unknown module {module!r}; known: {', '.join(MODULES)}")
    if options.transport != "zenoh":
        raise OptionsError("a module run by hand needs transport = 'zenoh'")
    if not options.system_id:
        raise OptionsError("a module run by hand needs the run's system_id (--system-id)")
    if not options.zenoh_connect:
        raise OptionsError("a module run by hand needs a locator to connect to (--connect)")
    options = _with_launcher_options(options)
    endpoint = ZenohEndpoint(
        options.system_id, options.zenoh_mode, options.zenoh_connect, (options.zenoh_listen,)
    )
    config = ModuleConfig(module, spec, options, endpoint, str(out_dir), 0, remote=True)
    module_main(config)


_OWN_FIELDS = ("zenoh_mode", "zenoh_connect", "zenoh_listen", "system_id")


def _with_launcher_options(options: RuntimeOptions) -> RuntimeOptions:
    """``options``' transport settings with the rest of the launcher's options."""
    from .zenoh_transport import launcher_options, open_session

    session = open_session(options.zenoh_mode, options.zenoh_connect, ())
    try:
        fields = launcher_options(session, options.system_id, options.startup_timeout_s)
    finally:
        session.close()  # type: ignore[no-untyped-call]
    if fields is None:
        raise RuntimeSystemError(
            f"no launcher of system {options.system_id!r} answered at "
            f"{list(options.zenoh_connect)} within {options.startup_timeout_s} s"
        )
    known = {f.name for f in dataclasses.fields(RuntimeOptions)}
    values: dict[str, Any] = {
        k: tuple(v) if isinstance(v, list) else v for k, v in fields.items() if k in known
    }
    values.update({k: getattr(options, k) for k in _OWN_FIELDS})
    values["remote_modules"] = ()
    return RuntimeOptions(**values)
