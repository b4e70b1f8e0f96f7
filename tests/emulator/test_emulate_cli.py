"""`pdfs emulate` input errors: one clear line naming the fix, non-zero exit, nothing started."""

from __future__ import annotations

import pytest

from pdfs_host import cli
from pdfs_host.emulator import firmware_lib as fwl
from pdfs_host.emulator.runner import Emulator, EmulatorOptions
from pdfs_host.errors import PdfsError


@pytest.mark.parametrize("argv, words", [
    (["--faults", "corupt=1e-3"], "unknown fault 'corupt'"),
    (["--faults", "stall=5"], "T:D"),
    (["--flow", "jet=x"], "bad --flow"),
    (["--chunk-ms", "7"], "--chunk-ms 7"),
    (["--lookahead-ms", "0"], "--lookahead-ms"),
    (["--seed", "-1"], "--seed -1"),
    (["--tcp", "70000"], "--tcp 70000"),
])
def test_bad_options_are_one_clear_line(argv, words, capsys, tmp_path):
    port_file = tmp_path / "port"
    rc = cli.main(["emulate", "--port-file", str(port_file), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and err[0].startswith("pdfs: error: ") and words in err[0]
    assert not port_file.exists()


@pytest.mark.slow
def test_a_flash_file_serves_one_emulator_at_a_time(tmp_path):
    lib = fwl.locate_library(quiet=False)
    flash = tmp_path / "flash.bin"
    first = Emulator(EmulatorOptions(flash_path=flash, library=lib))
    try:
        with pytest.raises(PdfsError) as exc:
            Emulator(EmulatorOptions(flash_path=flash, library=lib))
        assert "in use by another emulator" in str(exc.value) and "--flash" in str(exc.value)
    finally:
        first.close()
    Emulator(EmulatorOptions(flash_path=flash, library=lib)).close()     # free again
