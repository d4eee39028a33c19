"""`darlei sample` and `darlei mutate` through the real entry point, bad genome files included."""

import json
import subprocess
import sys

import mujoco
import pytest

from darlei.cli import main
from darlei.morphology.genome import Genome


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_sample_writes_unique_valid_creatures(tmp_path, capsys):
    code, out, err = run(capsys, "sample", "--count", "5", "--seed", "2", "--out", str(tmp_path))
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 6 and lines[-1].startswith("wrote 5 creatures")
    jsons = sorted(tmp_path.glob("*.json"))
    assert len(jsons) == 5 and len(list(tmp_path.glob("*.xml"))) == 5
    for path, line in zip(jsons, lines, strict=False):
        genome = Genome.from_json(path.read_text())
        assert line == (f"{genome.id}: {genome.num_limbs} limbs, {genome.num_joints} joints, "
                        f"{len(genome.leaves())} feet")
        model = mujoco.MjModel.from_xml_path(str(path.with_suffix(".xml")))
        assert model.nu == genome.num_joints


def test_sample_is_reproducible_and_takes_config_overrides(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        assert run(capsys, "sample", "-n", "3", "-s", "4", "-o", str(d))[0] == 0
    assert [p.read_bytes() for p in sorted(a.iterdir())] == \
        [p.read_bytes() for p in sorted(b.iterdir())]
    c = tmp_path / "c"
    code, _, err = run(capsys, "sample", "-n", "3", "-s", "4", "-o", str(c),
                       "--set", "morphology.max_limbs=3")
    assert code == 0, err
    assert all(Genome.from_json(p.read_text()).num_limbs <= 3 for p in c.glob("*.json"))
    code, _, err = run(capsys, "sample", "-n", "1", "--set", "morphology.max_limb=3")
    assert code == 2 and "max_limbs" in err


def test_mutate_writes_the_child_and_names_the_operator(tmp_path, capsys):
    assert run(capsys, "sample", "-n", "1", "-s", "1", "-o", str(tmp_path))[0] == 0
    parent_file = next(tmp_path.glob("*.json"))
    parent = Genome.from_json(parent_file.read_text())
    out_dir = tmp_path / "kids"
    code, out, err = run(capsys, "mutate", str(parent_file), "--seed", "3", "--out", str(out_dir))
    assert code == 0, err
    child = Genome.from_json((out_dir / f"{parent.id}-m3.json").read_text())
    assert (out_dir / f"{parent.id}-m3.xml").exists()
    assert child.parent_id == parent.id and out.startswith(f"{child.mutation}: {parent.id}")


def _bad_files(tmp_path, good):
    data = json.loads(good)
    cyc = json.loads(good)
    cyc["limbs"][0]["parent"], cyc["limbs"][0]["site"] = cyc["limbs"][-1]["id"], "end"
    many = json.loads(good)
    many["limbs"] = [dict(many["limbs"][0], id=k, twin=None, theta=0, phi=180, parent=None,
                          site="torso") for k in range(12)]
    many["next_limb_id"] = 12
    cases = {
        "truncated": good[: len(good) // 2],
        "wrongtype": json.dumps(dict(data, limb_density=[1])),
        "unknown": json.dumps(dict(data, colour="red")),
        "cycle": json.dumps(cyc),
        "toomany": json.dumps(many),
        "binary": b"\xff\xfe\x00",
    }
    paths = {}
    for key, text in cases.items():
        p = tmp_path / f"{key}.json"
        (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
        paths[key] = p
    paths["missing"] = tmp_path / "nope.json"
    return paths


@pytest.mark.parametrize("case, needle", [
    ("truncated", "not valid JSON"), ("wrongtype", "limb_density"), ("unknown", "colour"),
    ("cycle", "cycle"), ("toomany", "12 limbs"), ("binary", "genome"), ("missing", "cannot read"),
])
def test_bad_genome_files_give_one_line_errors(tmp_path, capsys, case, needle):
    assert run(capsys, "sample", "-n", "1", "-s", "1", "-o", str(tmp_path))[0] == 0
    good = next(tmp_path.glob("*.json")).read_text()
    path = _bad_files(tmp_path, good)[case]
    code, out, err = run(capsys, "mutate", str(path), "-o", str(tmp_path / "o"))
    assert code == 2 and out == ""
    assert err.startswith("darlei: error: ") and needle in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_bad_genome_file_through_the_installed_script(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "darlei.unimal/1", "id": 5}')
    proc = subprocess.run([sys.executable, "-m", "darlei", "mutate", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "genome" in proc.stderr
