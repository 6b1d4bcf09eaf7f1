"""Freed memory handed back to the system after a step (pmps.core.memory)."""
import pmps.core.memory as memory


def test_trim_only_on_ranks_with_many_particles(monkeypatch):
    calls = []
    monkeypatch.setattr(memory, "_MALLOC_TRIM", lambda pad: calls.append(pad) or 1)
    assert not memory.release_freed_memory(memory.TRIM_FROM_PARTICLES - 1)
    assert calls == []
    assert memory.release_freed_memory(memory.TRIM_FROM_PARTICLES)
    assert calls == [0]                       # every free page, no padding kept


def test_without_malloc_trim_nothing_is_done(monkeypatch):
    monkeypatch.setattr(memory, "_MALLOC_TRIM", None)
    assert not memory.release_freed_memory(10 ** 9)


def test_glibc_gives_pages_back():
    """On glibc (this machine's C library) the trim is found and runs."""
    import platform
    if platform.libc_ver()[0] != "glibc":
        import pytest
        pytest.skip("not glibc")
    assert memory._MALLOC_TRIM is not None
    assert memory.release_freed_memory(memory.TRIM_FROM_PARTICLES)
