"""One module of a zenoh system, run by hand in this process — on another host, say:
``selfmotion module arm EXPERIMENT.toml --connect tcp/HOST:PORT --system-id ID``.

The launcher (``selfmotion run EXPERIMENT.toml --processes --transport zenoh --remote arm
--system-id ID``) does not start the module; it waits for it to get ready like the others
and supervises it through its heartbeat.  The module needs what the launcher's modules get
from their parent: the same experiment file and runtime options (checked through the control
record's :func:`~.options.config_digest`), the run's system id and a locator to connect to.
It has no parent to watch: it ends on the launcher's stop request, SIGTERM, or its last tick.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import OptionsError
from ..experiment_file import ExperimentSpec
from .layout import MODULES
from .modules import module_main
from .options import ModuleConfig, RuntimeOptions


def run_module_here(
    spec: ExperimentSpec, module: str, options: RuntimeOptions, out_dir: str | Path = "."
) -> None:
    """Run ``module`` of the zenoh system ``options.system_id`` in this process, connecting to
    ``options.zenoh_connect`` (module docstring).  Raises :class:`OptionsError` for options
    that name no zenoh system to join; what the module raises otherwise."""
    from .zenoh_transport import ZenohEndpoint

    if module not in MODULES:
        raise OptionsError(f"unknown module {module!r}; known: {', '.join(MODULES)}")
    if options.transport != "zenoh":
        raise OptionsError("a module run by hand needs transport = 'zenoh'")
    if not options.system_id:
        raise OptionsError("a module run by hand needs the run's system_id (--system-id)")
    if not options.zenoh_connect:
        raise OptionsError("a module run by hand needs a locator to connect to (--connect)")
    endpoint = ZenohEndpoint(
        options.system_id, options.zenoh_mode, options.zenoh_connect, (options.zenoh_listen,)
    )
    config = ModuleConfig(module, spec, options, endpoint, str(out_dir), 0, remote=True)
    module_main(config)
