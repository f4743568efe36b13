"""The compile cache: where packages live (a private directory, never through a link), what their key holds, a bad
package compiled again, and a warm start that plays the fresh compile's numbers bit for bit."""

from __future__ import annotations

import json
import logging
import os
import stat
import threading
import time

import pytest
import torch
from conftest import read_results, run_train_py

from fuzzytorch.training import aot_build, compile_cache


@pytest.fixture
def cache_env(tmp_path, monkeypatch):
    def point(path):
        monkeypatch.setenv(compile_cache.ENV, str(path))
        return path

    return point


def test_the_cache_directory_is_created_private(tmp_path, cache_env):
    path = cache_env(tmp_path / "a" / "b")
    assert compile_cache.cache_directory() == path
    for part in (tmp_path / "a", path):
        assert stat.S_IMODE(os.lstat(part).st_mode) == 0o700


@pytest.mark.parametrize("setting", ["off", "0", "False", "no"])
def test_the_cache_is_turned_off_by_its_variable(setting, monkeypatch):
    monkeypatch.setenv(compile_cache.ENV, setting)
    assert compile_cache.cache_directory() is None


def test_a_symlinked_cache_directory_is_refused_and_nothing_is_written_through_it(tmp_path, cache_env, caplog):
    real = tmp_path / "elsewhere"
    real.mkdir(mode=0o700)
    (tmp_path / "link").symlink_to(real)
    cache_env(tmp_path / "link")
    with caplog.at_level(logging.WARNING, logger="fuzzytorch"):
        assert compile_cache.cache_directory() is None
    assert "is a symbolic link" in caplog.text and f"{compile_cache.ENV}=off" in caplog.text
    assert list(real.iterdir()) == []


@pytest.mark.parametrize("mode", [0o770, 0o707])
def test_a_cache_directory_others_can_write_is_refused(tmp_path, cache_env, caplog, mode):
    path = cache_env(tmp_path / "shared")
    path.mkdir()
    os.chmod(path, mode)
    with caplog.at_level(logging.WARNING, logger="fuzzytorch"):
        assert compile_cache.cache_directory() is None
    assert "writable by other users" in caplog.text


def test_a_cache_directory_inside_a_directory_anyone_can_write_is_refused(tmp_path, cache_env, caplog):
    open_to_all = tmp_path / "open"
    open_to_all.mkdir()
    os.chmod(open_to_all, 0o777)  # (no sticky bit: anyone could swap the cache directory for their own)
    cache_env(open_to_all / "cache")
    with caplog.at_level(logging.WARNING, logger="fuzzytorch"):
        assert compile_cache.cache_directory() is None
    assert "writable by other users" in caplog.text
    os.chmod(open_to_all, 0o770)  # a group's members could swap it too
    assert compile_cache.cache_directory() is None
    os.chmod(open_to_all, 0o1777)  # sticky, as /tmp: only the owner may move an entry
    assert compile_cache.cache_directory() == open_to_all / "cache"


def test_a_file_where_the_cache_directory_should_be_is_refused(tmp_path, cache_env):
    path = cache_env(tmp_path / "file")
    path.write_text("not a directory")
    assert compile_cache.cache_directory() is None


def test_the_key_names_the_configuration_the_inputs_and_the_options():
    x = torch.zeros(3, 16, dtype=torch.float64)
    key = compile_cache.cache_key("cfg", [x], [], {"a": 1})
    assert key == compile_cache.cache_key("cfg", [x.clone()], [], {"a": 1})  # values never enter: the seed neither
    others = {compile_cache.cache_key("other cfg", [x], [], {"a": 1}),
              compile_cache.cache_key("cfg", [torch.zeros(3, 32, dtype=torch.float64)], [], {"a": 1}),
              compile_cache.cache_key("cfg", [x.float()], [], {"a": 1}),
              compile_cache.cache_key("cfg", [x.t().contiguous().t()], [], {"a": 1}),  # other strides
              compile_cache.cache_key("cfg", [x], [], {"a": 2})}
    assert key not in others and len(others) == 5


@pytest.mark.parametrize("damage", ["garbage", "checksum", "other key", "link", "path in the record"])
def test_a_bad_package_is_reported_removed_and_not_loaded(tmp_path, cache_env, caplog, damage):
    directory = cache_env(tmp_path / "cache")
    directory.mkdir(mode=0o700)
    key = "f" * 40
    name = f"{key}.{'0' * 16}.pt2"
    package, meta = directory / name, directory / f"{key}.json"
    planted = tmp_path / "planted.pt2"
    planted.write_bytes(b"PK")
    if damage == "link":
        package.symlink_to(planted)
    else:
        package.write_bytes(b"not a package")
    digest = compile_cache._sha256(package) if damage == "garbage" else "0" * 64
    meta.write_text(json.dumps({"key": "e" * 40 if damage == "other key" else key, "sha256": digest, "inputs": 2,
                                "package": "../planted.pt2" if damage == "path in the record" else name}))
    with caplog.at_level(logging.WARNING, logger="fuzzytorch"):
        assert compile_cache._load(directory, key, 2) is None
    assert f"the package {key}" in caplog.text and "compiling it again" in caplog.text
    assert not meta.exists() and planted.read_bytes() == b"PK"  # a link is removed, never what it points to
    assert not os.path.lexists(package) or damage == "path in the record"


def test_pruning_keeps_the_recent_keys_and_removes_what_a_killed_process_left(tmp_path, monkeypatch):
    directory = tmp_path / "cache"
    directory.mkdir(mode=0o700)
    monkeypatch.setattr(compile_cache, "MAX_PACKAGES", 2)
    old = 1_000_000_000
    for i in range(3):
        name = f"{i:040x}.{'0' * 16}.pt2"
        (directory / name).write_bytes(b"x")
        os.utime(directory / name, (old, old))  # (a package no record names is removed once 10 min old)
        (directory / f"{i:040x}.json").write_text(json.dumps({"package": name}))
        os.utime(directory / f"{i:040x}.json", (old + i, old + i))  # key 0 the least recently used
    (directory / f"{'a' * 40}.{'1' * 16}.pt2").write_bytes(b"orphan")
    (directory / ".build-x").mkdir()
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep").write_text("kept")
    (directory / ".build-link").symlink_to(outside)
    for path in (directory / f"{'a' * 40}.{'1' * 16}.pt2", directory / ".build-x"):
        os.utime(path, (old, old))
    os.utime(directory / ".build-link", (old, old), follow_symlinks=False)
    compile_cache._prune(directory)
    assert sorted(p.name for p in directory.iterdir()) == sorted(
        [f"{i:040x}.json" for i in (1, 2)] + [f"{i:040x}.{'0' * 16}.pt2" for i in (1, 2)])
    assert (outside / "keep").read_text() == "kept"  # a link is removed, never followed


@pytest.mark.slow
def test_a_warm_start_is_the_fresh_compile_bit_for_bit(tmp_path, monkeypatch):
    """Two processes of `python train.py`: the first compiles and keeps the packages (the chunk, the greedy games),
    the second loads them in well under a second and plays the same run (every checkpoint tensor equal; only the
    times and torch's own global generator, which no tick reads, differ)."""
    monkeypatch.setenv(compile_cache.ENV, str(tmp_path / "cache"))
    overrides = ["learners=2", "train.episodes=3", "game.max_steps=150", "train.progress=false",
                 "train.compile=true"]
    for name in ("fresh", "warm"):
        proc = run_train_py([*overrides, f"hydra.run.dir={tmp_path / name}"], cwd=tmp_path, timeout=900)
        assert proc.returncode == 0, proc.stderr[-2000:]
    fresh, warm = read_results(tmp_path / "fresh"), read_results(tmp_path / "warm")
    assert fresh["engine"] == warm["engine"] == "compiled"
    assert warm["compile_time_s"] < 1.0 < fresh["compile_time_s"]
    # the chunk's package and the greedy games' (the selection games' 16 starts and the final evaluation's 4 share one)
    assert len(list((tmp_path / "cache").glob("*.pt2"))) == len(list((tmp_path / "cache").glob("*.json"))) == 2
    a, b = (torch.load(tmp_path / name / "last.pt", weights_only=True)["trainer"] for name in ("fresh", "warm"))
    compared = 0

    def same(x, y, where):
        nonlocal compared
        if where in ("/time", "/rng/torch"):
            return
        if isinstance(x, dict):
            assert x.keys() == y.keys(), where
            for k in x:
                same(x[k], y[k], f"{where}/{k}")
        elif isinstance(x, (list, tuple)):
            assert len(x) == len(y), where
            for i, (u, v) in enumerate(zip(x, y, strict=True)):
                same(u, v, f"{where}[{i}]")
        elif isinstance(x, torch.Tensor):
            assert torch.equal(x, y), where
            compared += 1
        else:
            assert x == y, where

    same(a, b, "")
    assert compared > 20


def test_the_key_names_the_options_every_build_adds(monkeypatch):
    x = torch.zeros(3, 16, dtype=torch.float64)
    key = compile_cache.cache_key("cfg", [x], [], {"a": 1})
    monkeypatch.setitem(aot_build.BUILD_OPTIONS, "aot_inductor.precompile_headers", True)
    assert compile_cache.cache_key("cfg", [x], [], {"a": 1}) != key


class _Builder:
    """A stand-in for inductor's ``CppBuilder``: the name and kind the overlap reads."""

    def __init__(self, name, compile_only=True):
        self._name, self._compile_only = name, compile_only


def test_the_wrapper_compiles_beside_the_kernels_and_the_link_waits_for_both(monkeypatch):
    from torch._inductor import cpp_builder

    events, wrapper_running = [], threading.Event()

    def build(self):
        events.append(("start", self._name))
        if self._name.endswith(".wrapper"):
            wrapper_running.set()
            time.sleep(0.3)
        else:
            assert self._name != "x.kernel" or wrapper_running.wait(5)
        events.append(("end", self._name))

    monkeypatch.setattr(cpp_builder.CppBuilder, "build", build)
    with aot_build._wrapper_beside_kernels():
        cpp_builder.CppBuilder.build(_Builder("x.wrapper"))
        cpp_builder.CppBuilder.build(_Builder("x.kernel"))
        cpp_builder.CppBuilder.build(_Builder("x", compile_only=False))  # the link
    assert cpp_builder.CppBuilder.build is build  # restored
    order = [f"{what} {name}" for what, name in events]
    # the kernels started while the wrapper compiled; the link after both ended
    assert order.index("start x.kernel") < order.index("end x.wrapper")
    assert order.index("start x") > max(order.index("end x.wrapper"), order.index("end x.kernel"))


def test_a_failed_wrapper_compile_is_raised_where_the_kernels_are_joined(monkeypatch):
    from torch._inductor import cpp_builder

    built = []

    def build(self):
        if self._name.endswith(".wrapper"):
            raise RuntimeError("wrapper does not compile")
        built.append(self._name)

    monkeypatch.setattr(cpp_builder.CppBuilder, "build", build)
    with pytest.raises(RuntimeError, match="wrapper does not compile"), aot_build._wrapper_beside_kernels():
        cpp_builder.CppBuilder.build(_Builder("x.wrapper"))
        cpp_builder.CppBuilder.build(_Builder("x.kernel"))
        cpp_builder.CppBuilder.build(_Builder("x", compile_only=False))
    assert built == ["x.kernel"]  # never linked
    assert cpp_builder.CppBuilder.build is build


def test_without_a_thread_to_be_had_the_wrapper_compiles_first_as_without_the_overlap(monkeypatch):
    from torch._inductor import cpp_builder

    built = []

    def start(self):
        raise RuntimeError("can't start new thread")

    monkeypatch.setattr(cpp_builder.CppBuilder, "build", lambda self: built.append(self._name))
    monkeypatch.setattr(threading.Thread, "start", start)
    with aot_build._wrapper_beside_kernels():
        for name, compile_only in (("x.wrapper", True), ("x.kernel", True), ("x", False)):
            cpp_builder.CppBuilder.build(_Builder(name, compile_only=compile_only))
    assert built == ["x.wrapper", "x.kernel", "x"]


def test_the_isa_probe_runs_in_its_directory_beside_the_body(tmp_path, monkeypatch):
    import functools

    from torch._inductor import cpu_vec_isa

    seen, body_running = {}, threading.Event()

    @functools.cache
    def probe():
        assert body_running.wait(5)  # the body runs meanwhile
        seen["directory"] = os.environ["TORCHINDUCTOR_CACHE_DIR"]
        seen["thread"] = threading.current_thread() is not threading.main_thread()
        return []

    monkeypatch.setattr(cpu_vec_isa, "valid_vec_isa_list", probe)
    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", str(tmp_path / "before"))
    with aot_build._probe_while(tmp_path / "isa"):
        body_running.set()
    assert seen == {"directory": str(tmp_path / "isa"), "thread": True}  # done when the body is
    assert os.environ["TORCHINDUCTOR_CACHE_DIR"] == str(tmp_path / "before")
    with aot_build._probe_while(tmp_path / "again"):  # probed once a process
        pass
    assert probe.cache_info().misses == 1
