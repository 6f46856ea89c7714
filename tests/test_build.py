"""`cosim build` and `cosim validate`: real FMUs from a real toolchain, sources inside, rebuilt only
when the sources change."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import numpy as np
from fmpy import extract, simulate_fmu
from fmpy.build import build_platform_binary

from cosim.fmu_build import MODEL_FOLDERS, ensure_built, source_hash


def test_validate_reports_no_problems_for_the_three_fmus(plant_fmus):
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "validate"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for identifier in MODEL_FOLDERS.values():
        assert f"{identifier}.fmu: no problems" in proc.stdout


def test_validate_reports_a_broken_fmu(tmp_path):
    broken = tmp_path / "Broken.fmu"
    broken.write_bytes(b"not a zip")
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "validate", str(broken)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1 and "problem" in proc.stdout


def test_fmus_carry_their_sources_and_rebuild_from_them(plant_fmus, tmp_path):
    """A source FMU: delete its binary, compile the sources it carries with fmpy, same results."""
    for identifier, path in plant_fmus.items():
        names = zipfile.ZipFile(path).namelist()
        for source in ("sources/fmu_framework.c", "sources/model.c", "sources/model_table.c",
                       "sources/model_variables.h", "sources/fmu_framework.h"):
            assert source in names, (identifier, source)
        assert any(n.startswith("binaries/linux64/") for n in names)
        assert any(n.endswith(".mo") for n in names)  # the specification travels with it
    path = plant_fmus["ServoMotor"]
    unzipped = tmp_path / "ServoMotor"
    extract(path, unzipped)
    shutil.rmtree(unzipped / "binaries")
    build_platform_binary(unzipped, cmake_options={"CMAKE_C_STANDARD:STRING": "99",
                                                   "CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    rebuilt = tmp_path / "rebuilt.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", unzipped)
    shutil.move(str(rebuilt.with_suffix(".zip")), rebuilt)
    kwargs = dict(stop_time=0.01, output_interval=1e-4, start_values={"u": 5.0, "w": 10.0}, output=["i"])
    assert np.array_equal(simulate_fmu(str(rebuilt), **kwargs)["i"], simulate_fmu(path, **kwargs)["i"])


def test_build_is_skipped_when_sources_are_unchanged(tmp_path):
    messages = []
    ensure_built(["ServoMotor"], out_dir=tmp_path, log=messages.append)
    assert messages == ["building ServoMotor.fmu from models_src/servo_motor/"]
    ensure_built(["ServoMotor"], out_dir=tmp_path, log=messages.append)
    assert len(messages) == 1  # up to date: nothing rebuilt
    (tmp_path / "ServoMotor.fmu").unlink()
    ensure_built(["ServoMotor"], out_dir=tmp_path, log=messages.append)
    assert len(messages) == 2  # a missing FMU is rebuilt
    assert len({source_hash(folder) for folder in MODEL_FOLDERS}) == 3
