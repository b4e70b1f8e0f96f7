"""PlatformIO `test_framework = custom` runner for cmocka test programs.

PlatformIO loads this file for every test folder `firmware/test/test_*/` (see
platformio/test/runners/factory.py). Each folder is one test program whose `main()`
calls `cmocka_run_group_tests*()`; PlatformIO builds it (`__test` target) and this
runner executes it and turns cmocka's output into PlatformIO test cases.

Why not PlatformIO's own native reader: cmocka writes results to stdout (buffered when
piped) and failure details to stderr, so over pipes the two arrive out of order and a
crash loses what was still buffered. Here the program runs with
CMOCKA_MESSAGE_OUTPUT=SUBUNIT (everything on stdout, each test announced before it runs)
on a pseudo-terminal (line-buffered, stdout and stderr in order). A test that starts and
never reports (crash, sanitizer abort) is reported as failed by name.

Options read from the env section of platformio.ini:
  custom_test_timeout = 120   ; seconds per test program before it is killed
"""

import os
import pty
import re
import select
import signal
import subprocess
import time

import click

from platformio.test.exception import UnitTestError
from platformio.test.result import TestCase, TestCaseSource, TestStatus
from platformio.test.runners.base import TestRunnerBase

DEFAULT_TIMEOUT_S = 120.0
_SOURCE_RE = re.compile(r"^(?P<file>[^\s:][^:]*):(?P<line>\d+): (?:error|warning): ")
_RESULT_RE = re.compile(r"^(?P<kind>test|success|successful|failure|fail|skip|error|xfail)\s*:\s*(?P<name>.*?)(?P<open>\s*\[)?\s*$")


class SubunitParser:
    """Parses cmocka's subunit (v1, text) output line by line into TestCases."""

    def __init__(self, on_case):
        self.on_case = on_case
        self.running = None  # name of the test announced by "test:" and not yet finished
        self._detail = None  # (kind, name, lines) while inside "failure: name [" ... "]"

    def feed(self, line):
        """Returns True when the line was part of the protocol (not echoed raw)."""
        text = line.rstrip("\n")
        if self._detail is not None:
            if text.strip() == "]":
                kind, name, lines = self._detail
                self._detail = None
                self._finish(kind, name, lines)
            else:
                self._detail[2].append(text)
            return True
        match = _RESULT_RE.match(text)
        if not match:
            return False
        kind, name = match.group("kind"), match.group("name").strip()
        if kind == "test":
            self.running = name
        elif match.group("open"):
            self._detail = (kind, name, [])
        else:
            self._finish(kind, name, [])
        return True

    def _finish(self, kind, name, lines):
        self.running = None
        if kind in ("success", "successful", "xfail"):
            status = TestStatus.PASSED
        elif kind == "skip":
            status = TestStatus.SKIPPED
        else:
            status = TestStatus.FAILED
        source = None
        details = []
        for line in (item.strip() for item in lines):
            found = _SOURCE_RE.match(line)
            if found and source is None:
                # cmocka: "<file>:<line>: error: Failure!" -> the case's source
                source = TestCaseSource(found.group("file"), int(found.group("line")))
                rest = line[found.end():].strip()
                if rest and rest != "Failure!":
                    details.append(rest)
            elif line:
                details.append(line)
        message = "; ".join(details) or None
        self.on_case(TestCase(name, status, message=message, source=source, stdout="\n".join(lines)))


class CustomTestRunner(TestRunnerBase):
    NAME = "cmocka"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._parser = SubunitParser(self._add_case)

    def _add_case(self, case):
        self.test_suite.add_case(case)
        click.echo(case.humanize())

    def _option(self, name, default):
        return self.project_config.get(f"env:{self.test_suite.env_name}", name, default)

    def _program(self):
        build_dir = self.project_config.get("platformio", "build_dir")
        cmd = [os.path.join(build_dir, self.test_suite.env_name, "program")]
        if not os.path.isfile(cmd[0]):
            raise UnitTestError(f"test program {cmd[0]} was not built")
        if self.options.program_args:
            cmd.extend(self.options.program_args)
        return cmd

    def stage_testing(self):
        if self.options.without_testing:
            return None
        click.secho("Testing...", bold=True)
        timeout_s = float(self._option("custom_test_timeout", DEFAULT_TIMEOUT_S))
        env = dict(os.environ, CMOCKA_MESSAGE_OUTPUT="SUBUNIT")
        returncode, timed_out = self._run_on_pty(self._program(), env, timeout_s)

        if self._parser.running is not None:
            why = f"timed out after {timeout_s:g} s" if timed_out else _describe_exit(returncode)
            self._add_case(
                TestCase(self._parser.running, TestStatus.FAILED, message=f"started but never finished: {why}")
            )
        failed = self.test_suite.get_status_nums(TestStatus.FAILED)
        if timed_out:
            raise UnitTestError(f"test program killed after {timeout_s:g} s (custom_test_timeout)")
        if returncode != 0 and not failed:
            raise UnitTestError(f"test program {_describe_exit(returncode)} with no failed test reported")
        if not self.test_suite.cases:
            raise UnitTestError("the test program reported no cmocka results (does main() call cmocka_run_group_tests?)")
        return None

    def _run_on_pty(self, cmd, env, timeout_s):
        master, slave = pty.openpty()
        try:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave, env=env, close_fds=True)
        except OSError as exc:
            os.close(master)
            os.close(slave)
            raise UnitTestError(f"cannot start {cmd[0]}: {exc}") from exc
        os.close(slave)
        deadline = time.monotonic() + timeout_s
        timed_out = False
        try:
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    timed_out = True
                    proc.kill()
                    break
                ready, _, _ = select.select([master], [], [], min(remaining, 0.5))
                if not ready:
                    if proc.poll() is not None:
                        # exited; drain whatever is left
                        ready = [master]
                    else:
                        continue
                try:
                    data = os.read(master, 65536)
                except OSError:  # EIO: every writer closed the terminal
                    break
                if not data:
                    break
                self.on_testing_data_output(data)
        finally:
            os.close(master)
            returncode = proc.wait()
        if self._testing_output_buffer:
            self.on_testing_line_output(self._testing_output_buffer + "\n")
            self._testing_output_buffer = ""
        return returncode, timed_out

    def on_testing_line_output(self, line):
        if self._parser.feed(line):
            if self.options.verbose:
                click.echo(line, nl=False)
            return
        click.echo(line, nl=False)


def _describe_exit(returncode):
    if returncode is None:
        return "did not exit"
    if returncode < 0:
        try:
            return f"was killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"was killed by signal {-returncode}"
    return f"exited with code {returncode}"
