"""The output transaction: every earlier file survives a failed or interrupted run, and a run
never writes over its own inputs."""

from pathlib import Path

import pytest

from warp_mas.io.outputs import OutputPathError, Outputs, check_folder, input_paths


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp-" in p.name)


def test_commit_replaces_every_output_at_the_end(tmp_path):
    (tmp_path / "a.txt").write_text("old a")
    outputs = Outputs(tmp_path)
    a, b = outputs.path("a.txt"), outputs.path("b.txt")
    assert a.parent == tmp_path and a.name.startswith(".a.txt.tmp-") and a.suffix == ".txt"
    with outputs:
        a.write_text("new a")
        assert (tmp_path / "a.txt").read_text() == "old a"  # nothing replaced before the end
        b.write_text("new b")
    assert (tmp_path / "a.txt").read_text() == "new a" and (tmp_path / "b.txt").read_text() == "new b"
    assert outputs.final(a) == tmp_path / "a.txt" and leftovers(tmp_path) == []


@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
def test_failure_keeps_earlier_files_and_removes_only_temporaries(tmp_path, error):
    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "unrelated.txt").write_text("keep")
    outputs = Outputs(tmp_path)
    a, b = outputs.path("a.txt"), outputs.path("b.txt")
    with pytest.raises(type(error)):
        with outputs:
            a.write_text("half")
            raise error
    assert (tmp_path / "a.txt").read_text() == "old a"
    assert not (tmp_path / "b.txt").exists() and (tmp_path / "unrelated.txt").read_text() == "keep"
    assert leftovers(tmp_path) == []


def test_rollback_removes_only_the_folders_it_created(tmp_path):
    outputs = Outputs(tmp_path / "new" / "deeper")
    outputs.path("x.txt")
    assert (tmp_path / "new" / "deeper").is_dir()
    outputs.rollback()
    assert not (tmp_path / "new").exists() and tmp_path.is_dir()


def test_an_output_that_is_an_input_is_refused_before_anything_is_written(tmp_path):
    mask = tmp_path / "logo.png"
    mask.write_bytes(b"png bytes")
    outputs = Outputs(tmp_path / "." / "", inputs=[tmp_path / ".." / tmp_path.name / "logo.png"])
    with pytest.raises(OutputPathError, match="logo.png.*inputs"):
        outputs.path("logo.png")
    assert mask.read_bytes() == b"png bytes" and leftovers(tmp_path) == []


def test_input_paths_name_the_scene_file_and_the_data_files_of_objects(tmp_path):
    class Obj:
        source = str(tmp_path / "m.png")

    class FakeScene:
        objects = [Obj(), object()]

    assert input_paths(FakeScene(), "s.toml") == [Path("s.toml"), tmp_path / "m.png"]


def test_a_folder_below_a_file_is_refused_and_nothing_is_created(tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(OutputPathError, match="below.*file"):
        check_folder(a_file / "sub" / "deeper", "-o/--outdir")
    with pytest.raises(OutputPathError, match="not a folder"):
        Outputs(a_file)
    assert a_file.read_text() == "x"


def test_an_existing_folder_as_output_name_is_refused(tmp_path):
    (tmp_path / "x.png").mkdir()
    with pytest.raises(OutputPathError, match="folder"):
        Outputs(tmp_path).path("x.png")


def test_long_names_keep_their_temporaries_within_the_name_limit(tmp_path):
    from warp_mas.io.atomic import atomic_path

    name = "s" * 240 + ".exr"  # 244 characters: fits the usual 255-byte limit
    outputs = Outputs(tmp_path)
    temp = outputs.path(name)
    with outputs:
        with atomic_path(temp) as inner:  # a writer's own temporary next to ours
            assert len(inner.name) < 255
            inner.write_bytes(b"data")
    assert (tmp_path / name).read_bytes() == b"data" and leftovers(tmp_path) == []
