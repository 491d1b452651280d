"""The compiled-code cache (mrctrl.codegen) survives corrupt entries, unusable folders, hanging or broken
compilers and concurrent builders, always ending with a working Function that matches the uncompiled one.

Loading a corrupt library can kill the process (SIGBUS): those cases run in a subprocess, so that a
regression fails the test (exit code) instead of crashing pytest.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from mrctrl import codegen
from mrctrl.codegen import CodegenWarning, compile_function
from mrctrl.errors import InputError

GCC = shutil.which("gcc") or shutil.which("cc") or shutil.which("clang")
needs_cc = pytest.mark.skipif(GCC is None, reason="no C compiler")
posix_only = pytest.mark.skipif(os.name != "posix", reason="fake compilers are POSIX shell scripts")


def small_function(name: str = "cg_small", scale: float = 1.0) -> ca.Function:
    """A 3-input SX Function (scalar, 2-vector, scalar) with two outputs."""
    a, b, c = ca.SX.sym("a"), ca.SX.sym("b", 2), ca.SX.sym("c")
    return ca.Function(name, [a, b, c], [scale * a * b + ca.sin(c), ca.dot(b, b) - ca.exp(c) * a],
                       ["a", "b", "c"], ["y", "z"])


POINTS = [(0.0, [0.0, 0.0], 0.0), (1.5, [-2.0, 0.25], 0.7), (-3.0, [1e3, -1e-3], -2.2)]


def assert_same(g: ca.Function, f: ca.Function) -> None:
    for args in POINTS:
        for got, want in zip(g(*args), f(*args), strict=True):
            np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-14, atol=1e-300)


@pytest.fixture(autouse=True)
def fresh_codegen(tmp_path, monkeypatch):
    """A tmp cache folder, no inherited overrides and fresh process-wide codegen state per test."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("MRCTRL_CACHE_DIR", str(cache))
    for var in ("MRCTRL_NO_COMPILE", "MRCTRL_COMPILE_TIMEOUT", "CC"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(codegen, "_broken_compilers", {})
    monkeypatch.setattr(codegen, "_failed_entries", {})
    monkeypatch.setattr(codegen, "_private", None)
    monkeypatch.setattr(codegen, "_warned", set())
    return cache


def compile_quietly(f: ca.Function) -> ca.Function:
    """compile_function, asserting it gave no CodegenWarning."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        g = compile_function(f)
    assert not [w for w in caught if issubclass(w.category, CodegenWarning)], [str(w.message) for w in caught]
    return g


def entry(cache: Path) -> tuple[Path, dict, Path]:
    """The single entry of the cache: (manifest path, manifest, library path)."""
    manifests = sorted(cache.glob("*.json"))
    assert len(manifests) == 1, sorted(p.name for p in cache.iterdir())
    meta = json.loads(manifests[0].read_text())
    return manifests[0], meta, cache / meta["library"]


def assert_consistent(cache: Path) -> None:
    """The entry's library is exactly what its manifest records; no temporary files are left."""
    _, meta, lib = entry(cache)
    data = lib.read_bytes()
    assert len(data) == meta["size"] and hashlib.sha256(data).hexdigest() == meta["sha256"]
    assert not list(cache.glob(".*.tmp"))


def replace_file(path: Path, data: bytes) -> None:
    """Corrupt a cached file through a new inode (the library may still be mapped in this process)."""
    tmp = path.with_name(path.name + ".corrupt")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def fake_compiler(tmp_path: Path, body: str, name: str = "fakecc") -> str:
    """A shell script usable as $CC; ``$out`` is the -o argument, ``"$@"`` the original arguments."""
    script = tmp_path / name
    script.write_text("#!/bin/sh\nargs_out=''\nprev=''\nfor a in \"$@\"; do [ \"$prev\" = -o ] && args_out=$a; "
                      "prev=$a; done\nout=$args_out\n" + textwrap.dedent(body))
    script.chmod(0o755)
    return str(script)


CHILD = """
import json, os, sys, types, warnings
from pathlib import Path
import casadi as ca
import numpy as np
# mrctrl.codegen (and mrctrl.errors) only, without the package __init__ (scipy, models, ...): a faster start
package = types.ModuleType("mrctrl")
package.__path__ = [{package!r}]
sys.modules["mrctrl"] = package
from mrctrl import codegen
{source}
POINTS = {points!r}
f = small_function()
in_place = os.environ.get("TEST_TRUNCATE_IN_PLACE") == "1"
if in_place:  # load the entry, then truncate its library under this running process
    old = codegen.compile_function(f)
    lib = next(Path(os.environ["MRCTRL_CACHE_DIR"]).glob("*.so"))
    os.truncate(lib, lib.stat().st_size // 2)
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    g = codegen.compile_function(f)
for args in POINTS:
    for got, want in zip(g(*args), f(*args)):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-14, atol=1e-300)
print(json.dumps({{"class": g.class_name(), "warnings": [str(w.message) for w in caught]}}), flush=True)
if in_place:
    os._exit(0)  # unloading `old` (its mapped file is truncated) would kill the process: nothing can save it
"""


def start_child(**env: str) -> subprocess.Popen:
    """A fresh Python process that compiles small_function() through the cache and checks its results."""
    script = CHILD.format(package=str(Path(codegen.__file__).parent), source=inspect.getsource(small_function),
                          points=POINTS)
    return subprocess.Popen([sys.executable, "-c", script], env={**os.environ, **env}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish_child(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, f"child exited with {proc.returncode}:\n{err[-3000:]}"
    return json.loads(out.strip().splitlines()[-1])


# --- the normal path ---------------------------------------------------------------------------------------------


@needs_cc
@posix_only
def test_a_cache_hit_loads_the_verified_library_without_compiling(tmp_path, fresh_codegen, monkeypatch):
    log = tmp_path / "cc.log"
    monkeypatch.setenv("CC", fake_compiler(tmp_path, f'echo run >> "{log}"\nexec "{GCC}" "$@"\n'))
    f = small_function()
    g1 = compile_quietly(f)
    g2 = compile_quietly(f)
    assert g1.class_name() == g2.class_name() == "External"
    assert_same(g1, f)
    assert_same(g2, f)
    assert log.read_text().count("run") == 1  # the second call was a hit
    manifest, meta, lib = entry(fresh_codegen)
    assert sorted(p.name for p in fresh_codegen.iterdir()) == sorted([manifest.name, lib.name])
    assert meta["schema"] == codegen.MANIFEST_SCHEMA and meta["name"] == "cg_small"
    assert lib.name == f"cg_small_{meta['key']}-{meta['sha256'][:16]}.so"
    assert_consistent(fresh_codegen)


def test_no_compile_and_no_compiler_give_the_uncompiled_function(monkeypatch):
    f = small_function()
    monkeypatch.setenv("MRCTRL_NO_COMPILE", "1")
    assert compile_quietly(f) is f
    monkeypatch.delenv("MRCTRL_NO_COMPILE")
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    with pytest.warns(CodegenWarning, match="no C compiler found"):
        assert compile_function(f) is f


@needs_cc
def test_no_compile_zero_means_compile(monkeypatch):
    monkeypatch.setenv("MRCTRL_NO_COMPILE", "0")
    assert compile_quietly(small_function()).class_name() == "External"


# --- corrupt entries ---------------------------------------------------------------------------------------------


@needs_cc
def test_truncated_library_is_rebuilt_without_crashing_a_fresh_process(fresh_codegen):
    compile_quietly(small_function())
    _, meta, lib = entry(fresh_codegen)
    data = lib.read_bytes()
    replace_file(lib, data[: len(data) // 2])  # dlopen of this file dies with SIGBUS (exit 135)
    result = finish_child(start_child())
    assert result["class"] == "External"
    assert any("is corrupt" in w and str(lib) in w for w in result["warnings"]), result["warnings"]
    assert_consistent(fresh_codegen)
    assert lib.read_bytes() == data  # deterministic rebuild, same content-addressed name


@needs_cc
def test_library_truncated_under_a_running_process_is_reloaded_from_the_rebuilt_file(fresh_codegen):
    # the dynamic loader would hand back the corrupt mapping it loaded under the same path: codegen loads the
    # rebuilt file through an alias of the path instead
    result = finish_child(start_child(TEST_TRUNCATE_IN_PLACE="1"))
    assert result["class"] == "External"
    assert any("is corrupt" in w for w in result["warnings"]), result["warnings"]
    assert_consistent(fresh_codegen)


@needs_cc
@pytest.mark.parametrize("kind", ["empty", "junk", "elf-header-only", "same-size-junk"])
def test_empty_or_junk_library_is_rebuilt(fresh_codegen, kind):
    f = small_function()
    compile_quietly(f)
    _, _, lib = entry(fresh_codegen)
    data = lib.read_bytes()
    bad = {"empty": b"", "junk": b"this is not a library\n", "elf-header-only": data[:64],
           "same-size-junk": bytes(len(data))}[kind]
    replace_file(lib, bad)
    with pytest.warns(CodegenWarning, match="is corrupt"):
        g = compile_function(f)
    assert g.class_name() == "External"
    assert_same(g, f)
    assert_consistent(fresh_codegen)
    assert compile_quietly(f).class_name() == "External"  # healed: the next call is a quiet hit


@needs_cc
@pytest.mark.parametrize("fault", ["no-manifest", "no-library", "junk-manifest", "manifest-other-hash",
                                   "manifest-other-schema"])
def test_manifest_and_library_mismatch_self_heals(fresh_codegen, fault):
    f = small_function()
    compile_quietly(f)
    manifest, meta, lib = entry(fresh_codegen)
    if fault == "no-manifest":  # a reader arriving between the two renames of a publish
        manifest.unlink()
    elif fault == "no-library":  # a library evicted by another process
        lib.unlink()
    elif fault == "junk-manifest":
        replace_file(manifest, b"{not json")
    elif fault == "manifest-other-hash":
        replace_file(manifest, json.dumps({**meta, "sha256": "0" * 64}).encode())
    else:
        replace_file(manifest, json.dumps({**meta, "schema": 99}).encode())
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        g = compile_function(f)
    assert g.class_name() == "External"
    assert_same(g, f)
    assert_consistent(fresh_codegen)


@needs_cc
def test_a_verified_library_with_another_signature_is_evicted_and_rebuilt(tmp_path, fresh_codegen, monkeypatch):
    f = small_function()
    compile_quietly(f)
    manifest, meta, lib = entry(fresh_codegen)
    # a genuine library exporting cg_small with another signature, with a manifest that matches it exactly
    other_cache = tmp_path / "other"
    monkeypatch.setenv("MRCTRL_CACHE_DIR", str(other_cache))
    a = ca.SX.sym("a")
    compile_quietly(ca.Function("cg_small", [a], [2 * a], ["a"], ["y"]))
    _, _, other_lib = entry(other_cache)
    foreign = other_lib.read_bytes()
    sha = hashlib.sha256(foreign).hexdigest()
    foreign_lib = lib.with_name(f"cg_small_{meta['key']}-{sha[:16]}.so")
    foreign_lib.write_bytes(foreign)
    lib.unlink()
    manifest.write_text(json.dumps({**meta, "library": foreign_lib.name, "size": len(foreign), "sha256": sha}))
    monkeypatch.setenv("MRCTRL_CACHE_DIR", str(fresh_codegen))
    with pytest.warns(CodegenWarning, match="another signature"):
        g = compile_function(f)
    assert_same(g, f)
    assert not foreign_lib.exists()
    assert_consistent(fresh_codegen)


@needs_cc
def test_a_library_that_will_not_load_after_the_rebuild_gives_the_uncompiled_function(fresh_codegen, monkeypatch):
    calls = []
    real = codegen._load_external

    def load_only_the_build_check(lib, f):
        calls.append(lib)
        if len(calls) > 1:  # the check of the fresh build passes, loading the published entry fails
            raise RuntimeError("simulated dlopen failure")
        return real(lib, f)

    monkeypatch.setattr(codegen, "_load_external", load_only_the_build_check)
    f = small_function()
    with pytest.warns(CodegenWarning, match="cannot load the freshly built .*simulated dlopen failure"):
        g = compile_function(f)
    assert g is f
    assert not list(fresh_codegen.glob("*.json")) and not list(fresh_codegen.glob("*.so"))  # evicted


# --- unusable cache folders --------------------------------------------------------------------------------------


@needs_cc
@pytest.mark.parametrize("layout", ["cache-is-a-file", "cache-under-a-file", "read-only-folder",
                                    "write-refused"])
def test_unusable_cache_folder_warns_once_and_compiles_privately(tmp_path, monkeypatch, layout):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    if layout == "cache-is-a-file":
        cache = blocker
    elif layout == "cache-under-a-file":
        cache = blocker / "mrctrl"
    elif layout == "write-refused":  # what a 0o500 folder does to a non-root user, also when run as root
        cache = tmp_path / "refuses"
        real_write = codegen._atomic_write

        def refuse(path, data):
            if path.parent == cache:
                raise PermissionError(13, "Permission denied", str(path))
            real_write(path, data)

        monkeypatch.setattr(codegen, "_atomic_write", refuse)
    else:
        if os.geteuid() == 0:
            pytest.skip("root writes into a 0o500 folder anyway (the file layouts cover root)")
        cache = tmp_path / "ro"
        cache.mkdir()
        cache.chmod(0o500)
    monkeypatch.setenv("MRCTRL_CACHE_DIR", str(cache))
    f = small_function()
    try:
        with pytest.warns(CodegenWarning, match="cannot use the cache folder") as record:
            g = compile_function(f)
        messages = [str(w.message) for w in record if issubclass(w.category, CodegenWarning)]
        assert len(messages) == 1 and str(cache) in messages[0] and "private folder" in messages[0]
        assert g.class_name() == "External"
        assert_same(g, f)
        assert_same(compile_quietly(f), f)  # the private folder serves the rest of the process, quietly
        assert codegen._private is not None and list(codegen._private[1].glob("*.json"))
    finally:
        if layout == "read-only-folder":
            cache.chmod(0o700)


@needs_cc
def test_unwritable_home_without_cache_dir_warns_and_works(tmp_path, monkeypatch):
    home = tmp_path / "home_is_a_file"
    home.write_text("")
    monkeypatch.delenv("MRCTRL_CACHE_DIR")
    monkeypatch.setenv("HOME", str(home))
    f = small_function()
    with pytest.warns(CodegenWarning, match="cannot use the cache folder") as record:
        g = compile_function(f)
    assert str(home / ".cache" / "mrctrl") in str(record[0].message)
    assert_same(g, f)


@needs_cc
@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o002, 0o664)], ids=["umask022", "umask002"])
def test_published_files_follow_the_umask(fresh_codegen, umask, mode):
    old = os.umask(umask)
    try:
        compile_quietly(small_function())
    finally:
        os.umask(old)
    manifest, _, lib = entry(fresh_codegen)
    assert (lib.stat().st_mode & 0o777, manifest.stat().st_mode & 0o777) == (mode, mode)


# --- hanging or broken compilers ---------------------------------------------------------------------------------


@posix_only
def test_hanging_compiler_is_killed_after_the_timeout(tmp_path, fresh_codegen, monkeypatch):
    pidfile = tmp_path / "sleep.pid"
    monkeypatch.setenv("CC", fake_compiler(tmp_path, f'sleep 60 &\necho $! > "{pidfile}"\nwait\n'))
    monkeypatch.setenv("MRCTRL_COMPILE_TIMEOUT", "0.5")
    f = small_function()
    t0 = time.monotonic()
    with pytest.warns(CodegenWarning, match=r"did not finish cg_small within 0\.5 s .*killed"):
        g = compile_function(f)
    assert time.monotonic() - t0 < 10
    assert g is f
    t0 = time.monotonic()
    assert compile_quietly(small_function("cg_other")).name() == "cg_other"  # the compiler is not retried
    assert time.monotonic() - t0 < 0.4
    assert not fresh_codegen.exists() or not list(fresh_codegen.iterdir())
    pid = int(pidfile.read_text())  # the compiler's child was killed too (gone, or a zombie awaiting init)
    for _ in range(50):
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split(") ")[-1][0]
        except (FileNotFoundError, ProcessLookupError):
            break
        if state in "ZX":
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"the compiler's child {pid} is still running")


@pytest.mark.parametrize("raw", ["abc", "0", "-3", "nan", "1s"])
def test_bad_timeout_value_raises_a_clear_error(monkeypatch, raw):
    monkeypatch.setenv("MRCTRL_COMPILE_TIMEOUT", raw)
    with pytest.raises(InputError, match=f"MRCTRL_COMPILE_TIMEOUT must be a positive number.*{raw!r}"):
        compile_function(small_function())


def test_timeout_values(monkeypatch):
    assert codegen.compile_timeout() == codegen.DEFAULT_COMPILE_TIMEOUT == 120.0
    monkeypatch.setenv("MRCTRL_COMPILE_TIMEOUT", " 2.5 ")
    assert codegen.compile_timeout() == 2.5
    monkeypatch.setenv("MRCTRL_COMPILE_TIMEOUT", "inf")
    assert codegen.compile_timeout() is None


@posix_only
@pytest.mark.parametrize(("kind", "body", "reason"), [
    ("junk", 'printf "junk" > "$out"\n', "not an ELF file"),
    ("empty", ': > "$out"\n', "empty file"),
    ("nothing", "exit 0\n", "no output file"),
    ("other-symbol", "printf 'int not_it(void){{return 1;}}\\n' > \"$out.c\"\n"
                     '"{gcc}" -shared -fPIC "$out.c" -o "$out"\n', "does not load"),
], ids=["junk", "empty", "nothing", "other-symbol"])
def test_compiler_writing_junk_publishes_nothing(tmp_path, fresh_codegen, monkeypatch, kind, body, reason):
    if kind == "other-symbol" and GCC is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("CC", fake_compiler(tmp_path, body.format(gcc=GCC)))
    f = small_function()
    with pytest.warns(CodegenWarning, match=f"exited with 0 but its output for cg_small .*{reason}"):
        g = compile_function(f)
    assert g is f
    assert not fresh_codegen.exists() or not list(fresh_codegen.iterdir())


@needs_cc
@posix_only
def test_compiler_writing_a_truncated_library_publishes_nothing_and_does_not_crash(tmp_path, fresh_codegen):
    cc = fake_compiler(tmp_path, f'"{GCC}" "$@" || exit 1\nhead -c 6000 "$out" > "$out.t" && mv "$out.t" "$out"\n')
    result = finish_child(start_child(CC=cc))
    assert result["class"] != "External"
    assert any("is not a usable shared library (truncated" in w for w in result["warnings"]), result["warnings"]
    assert not fresh_codegen.exists() or not list(fresh_codegen.iterdir())


# --- concurrency -------------------------------------------------------------------------------------------------


@needs_cc
@posix_only
def test_concurrent_missers_of_one_entry_build_it_once(tmp_path, fresh_codegen):
    """Three processes missing the same entry at once: one compiles (holding the entry's build lock), the others
    wait and load its entry; all end with the compiled Function and the cache holds one consistent entry."""
    log = tmp_path / "cc.log"
    # a slow compiler (2 s), so that the three processes overlap: without the lock each would run it
    cc = fake_compiler(tmp_path, f'echo run >> "{log}"\nsleep 2\nexec "{GCC}" "$@"\n')
    children = [start_child(CC=cc) for _ in range(3)]
    results = [finish_child(child) for child in children]
    assert [r["class"] for r in results] == ["External"] * 3
    assert all(not r["warnings"] for r in results), results
    assert log.read_text().count("run") == 1
    assert not list(fresh_codegen.glob(".*.lock"))  # the lock went with the build
    assert_consistent(fresh_codegen)
