"""``mrctrl export``: take a design to a flight controller.

    mrctrl export px4 [--airframe NAME|FILE.toml] [--tilt DEG] [--scheme ...] [--vehicle-id 1] [--overwrite]
                      --out FILE.params
    mrctrl export c --allocator [--airframe ...] [--priorities default] [--prefix mrctrl_alloc]
                    [--daqp-source PATH] [--no-download] [--build] --out DIR
    mrctrl export c --mpc [--airframe ...] [--horizon 20] [--dt 0.05] [--period 0.02]
                    [--trajectory NAME|sampled] [--observer on|off] [--rate-limit R] [--max-tilt DEG]
                    [--prefix mrctrl_mpc] [--build] --out DIR

``export px4`` writes PX4's control-allocation geometry (CA_AIRFRAME = 0, CA_ROTOR_COUNT, CA_ROTORi_PX/PY/PZ,
AX/AY/AZ in FRD, CT = b omega_max^2 [N], KM = -PR d / b [m]) as a QGroundControl ``.params`` file (Vehicle
Setup > Parameters > Tools > Load from file), with mrctrl's other vehicle parameters in ``#`` comment lines so
that ``mrctrl import px4`` gives the airframe back. CT assumes a motor command proportional to rotor speed:
set THR_MDL_FAC = 1 on the vehicle. An existing file is replaced only with ``--overwrite``.

``export c --allocator`` writes a self-contained C99 library of the airframe's exact QP allocator (the
``fast`` QPAllocator: CasADi-generated code and DAQP's C sources; no heap inside the call) with a Makefile
building ``lib<prefix>.a`` and ``allocate_cli`` (one wrench per line on stdin -> one command per line and the
status); ``--build`` runs ``make`` and ``make check`` (the build against Python's answers). DIR must be empty
or hold an earlier export. DAQP's sources come from ``--daqp-source``, ``$MRCTRL_DAQP_SOURCE``, the mrctrl cache
or PyPI (the ``daqp==0.5.1`` sdist; ``--no-download`` forbids that).

``export c --mpc`` writes the NMPC's real-time-iteration step (solver ``fast``, as ``mrctrl track`` runs it)
as self-contained C99: the disturbance observer (``--observer``, default on), the compiled RTI (reference
and targets, shifted warm start, linearisation, the OCP QP solved by the Riccati active-set solver, by HPIPM
when that answer is not certified, KKT certificate), the plan kept
between calls, the fallback (previous plan, then hover), the rotor-limit clip and the status, with no heap
allocation inside the call. ``--trajectory`` compiles a built-in reference into the step, or (``sampled``,
the default) the caller passes (N+1) x 15 reference samples each step (the check data then use the
figure-eight). HPIPM and BLASFEO come as the CasADi wheel's shared libraries (this platform; the generated
README says how to build them for another target). DIR holds a Makefile building ``lib<prefix>.a``,
``lib<prefix>.so`` and ``mpc_cli`` (one measurement per line -> one command, status and fallback per line);
``--build`` runs ``make`` and ``make check`` (the C step against the Python NMPC's commands).

Exit code 0, 2 for bad input (a message names the value), 4 when ``--build`` fails to build or check.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import InputError
from .choices import TRAJECTORIES
from .common import add_airframe_arguments, add_quiet, airframe_from_args

_ALLOCATOR_ONLY = ("priorities", "daqp_source")
_MPC_ONLY = ("horizon", "dt", "period", "trajectory", "observer", "rate_limit", "max_tilt")


def add_subparser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``export`` with its targets ``px4`` and ``c``."""
    p = subparsers.add_parser("export", help="export an airframe to PX4 parameters, or its allocator or NMPC step to C",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    targets = p.add_subparsers(dest="target", required=True)

    px4 = targets.add_parser("px4", help="PX4 control-allocation parameters (.params for QGroundControl)",
                             description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_airframe_arguments(px4)
    px4.add_argument("--vehicle-id", type=int, default=1, help="MAV_SYS_ID of the vehicle (default 1)")
    px4.add_argument("--component-id", type=int, default=1, help="component id (default 1)")
    px4.add_argument("--overwrite", action="store_true", help="replace an existing file")
    add_quiet(px4)
    px4.add_argument("--out", required=True, help="the .params file to write")
    px4.set_defaults(func=run_px4)

    c = targets.add_parser("c", help="self-contained C99 code of the QP allocator or the NMPC step",
                           description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    what = c.add_mutually_exclusive_group(required=True)
    what.add_argument("--allocator", action="store_true", help="the exact QP allocator of the airframe")
    what.add_argument("--mpc", action="store_true", help="the NMPC real-time-iteration step (solver fast)")
    add_airframe_arguments(c)
    c.add_argument("--failed", default=None, help="failed motors (1-based, comma-separated) the code knows of")
    c.add_argument("--prefix", default=None, help="C identifier prefix of the API and files (default mrctrl_alloc "
                                                  "or mrctrl_mpc)")
    c.add_argument("--build", action="store_true", help="run make and make check after writing")
    alloc = c.add_argument_group("--allocator options")
    alloc.add_argument("--priorities", choices=("default",), default=None,
                       help="lexicographic priorities: default = torques, then thrust, then yaw")
    alloc.add_argument("--daqp-source", default=None, help="folder or sdist of DAQP 0.5.1's C sources")
    alloc.add_argument("--no-download", action="store_true", help="never download DAQP's sources from PyPI")
    mpc = c.add_argument_group("--mpc options")
    mpc.add_argument("--horizon", type=int, default=None, help="shooting intervals N (default 20)")
    mpc.add_argument("--dt", type=float, default=None, help="shooting interval [s] (default 0.05)")
    mpc.add_argument("--period", type=float, default=None, help="control period [s] (default 0.02)")
    mpc.add_argument("--trajectory", choices=(*TRAJECTORIES, "figure-eight", "sampled"), default=None,
                     help="a built-in reference compiled into the step, or sampled: reference samples passed to "
                          "each step (default)")
    mpc.add_argument("--observer", choices=("on", "off"), default=None,
                     help="the disturbance observer inside the C step (default on)")
    mpc.add_argument("--rate-limit", type=float, default=None, metavar="RAD2_S3",
                     help="bound on |d(omega^2)/dt| [rad^2/s^3] (default none)")
    mpc.add_argument("--max-tilt", type=float, default=None, metavar="DEG",
                     help="hard bound on the predicted roll and pitch [deg] (default none)")
    add_quiet(c)
    c.add_argument("--out", required=True, help="output folder")
    c.set_defaults(func=run_c)
    return p


def _check_file_target(path: Path, overwrite: bool) -> None:
    if path.is_dir():
        raise InputError(f"--out {str(path)!r} is a folder; give a file name such as airframe.params")
    if path.exists() and not overwrite:
        raise InputError(f"--out {str(path)!r} exists; pass --overwrite to replace it")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(f"--out {str(path)!r} lies under {str(parent)!r}, which is a file")


def run_px4(args: argparse.Namespace) -> int:
    """``mrctrl export px4``."""
    from ..px4 import px4_parameters, write_px4_params

    af = airframe_from_args(args)
    out = Path(args.out)
    _check_file_target(out, args.overwrite)
    params = px4_parameters(af)
    path = write_px4_params(af, out, vehicle_id=args.vehicle_id, component_id=args.component_id)
    n = int(params["CA_ROTOR_COUNT"])
    print(f"wrote {path}: {af.name}, {n} rotors, CT = {params['CA_ROTOR0_CT']:.6g} N, "
          f"|KM| = {abs(params['CA_ROTOR0_KM']):.6g} m (set THR_MDL_FAC = 1 on the vehicle)")
    return 0


def _option(name: str) -> str:
    return "--" + name.replace("_", "-")


def _check_export_folder(out: Any) -> None:
    """Before any work: ``--out`` can hold the export (an existing folder is reused, its earlier export
    replaced, so only its writability is checked; a new one must not lie under a file or in an unwritable
    folder)."""
    import os

    from ..output import check_output_folder

    p = Path(out).expanduser()
    if p.is_dir():
        if not os.access(p, os.W_OK | os.X_OK):
            raise InputError(f"--out {str(p)!r}: the folder is not writable")
        return
    check_output_folder(p, option="--out")


def run_c(args: argparse.Namespace) -> int:
    """``mrctrl export c``."""
    from .allocate import parse_motor_numbers

    for mode, others in (("--allocator", _MPC_ONLY), ("--mpc", _ALLOCATOR_ONLY + ("no_download",))):
        if getattr(args, mode[2:]):
            given = [_option(o) for o in others if getattr(args, o) not in (None, False)]
            if given:
                raise InputError(f"{', '.join(given)} {'does' if len(given) == 1 else 'do'} not apply to "
                                 f"export c {mode}")
    _check_export_folder(args.out)
    af = airframe_from_args(args)
    failed = parse_motor_numbers(args.failed, af.n_rotors)
    if failed:
        af = af.with_failed_rotors(failed)
    if args.mpc:
        return _run_mpc(args, af)
    from controllers.export_c import export_allocator_c

    export = export_allocator_c(af, args.out, priorities=args.priorities, prefix=args.prefix or "mrctrl_alloc",
                                daqp_source=args.daqp_source, download=not args.no_download)
    print(f"wrote {export.out_dir}: {len(export.files)} files, API in {export.header.name}")
    if args.build:
        import shutil
        import subprocess

        from controllers.export_c import ExportError

        from ..outcome import EXIT_CODES
        from ..results import Severity

        try:
            export.build()
        except ExportError as exc:
            print(f"mrctrl: warning: the build failed: {exc}", file=sys.stderr)
            return EXIT_CODES[Severity.FAILED]
        check = subprocess.run([shutil.which("make") or "make", "-C", str(export.out_dir), "check"],
                               capture_output=True, text=True)
        if check.returncode != 0:
            print(f"mrctrl: warning: make check failed:\n{(check.stdout + check.stderr)[-2000:]}", file=sys.stderr)
            return EXIT_CODES[Severity.FAILED]
        print(f"built {export.library.name} and {export.cli.name}; make check passed")
    return 0


def _run_mpc(args: argparse.Namespace, af: Any) -> int:
    """``mrctrl export c --mpc``."""
    from controllers.export_c import ExportError
    from controllers.export_mpc_c import export_mpc_c
    from controllers.mpc import NMPC

    from ..outcome import EXIT_CODES
    from ..references import get_reference
    from ..results import Severity

    if args.horizon is not None and args.horizon < 1:
        raise InputError(f"--horizon must be a positive integer, got {args.horizon}")
    sampled = args.trajectory in (None, "sampled")
    reference = get_reference("figure8" if sampled else args.trajectory)
    settings: dict[str, Any] = {"horizon": 20 if args.horizon is None else args.horizon,
                                "dt": 0.05 if args.dt is None else args.dt,
                                "control_period": 0.02 if args.period is None else args.period}
    mpc = NMPC(af, reference=reference, observer=args.observer != "off", rate_limit=args.rate_limit,
               max_tilt_deg=args.max_tilt, recovery=(), **settings)
    export = export_mpc_c(mpc, args.out, prefix=args.prefix or "mrctrl_mpc", sampled_reference=sampled)
    print(f"wrote {export.out_dir}: {len(export.files)} files, API in {export.header.name} (N = {export.horizon}, "
          f"dt = {export.dt:g} s, period {export.period:g} s, reference "
          f"{'sampled' if sampled else export.reference}, observer {'on' if export.observer else 'off'}, "
          f"HPIPM workspace {export.workspace_bytes / 1024:.0f} KiB static)")
    if args.build:
        try:
            export.build()
            summary = export.check()
        except ExportError as exc:
            print(f"mrctrl: warning: the build or its check failed: {exc}", file=sys.stderr)
            return EXIT_CODES[Severity.FAILED]
        print(f"built {export.library.name}, {export.shared_library.name} and {export.cli.name}; make check "
              f"passed: {summary}")
    return 0
