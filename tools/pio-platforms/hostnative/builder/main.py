"""SCons build script of the `hostnative` development platform (pdfs project).

Builds with the host's gcc from PATH. What it builds is chosen per environment with
custom options in platformio.ini:

  custom_artifact = program   ; an executable `program` (default; `pio run -t exec` runs it)
  custom_artifact = shared    ; a shared library $BUILD_DIR/<custom_progname>.so, compiled -fPIC
  custom_artifact = static    ; a static library $BUILD_DIR/<custom_progname>.a
  custom_progname = libname   ; file name (without suffix) for shared / static
  custom_cc = gcc             ; C compiler (custom_cxx for C++), e.g. clang

`pio test` always builds the test program (artifact forced to `program`), so an
environment whose sources have no main() can still run its unit tests.
Sources come from build_src_filter (PlatformIO globs them, so new files are picked up).
"""

import sys

from SCons.Script import AlwaysBuild, Default, DefaultEnvironment  # pylint: disable=import-error

env = DefaultEnvironment()

ARTIFACTS = ("program", "shared", "static")

env.Replace(
    AR="ar",
    AS=env.GetProjectOption("custom_cc", "gcc"),
    CC=env.GetProjectOption("custom_cc", "gcc"),
    CXX=env.GetProjectOption("custom_cxx", "g++"),
    RANLIB="ranlib",
    PROGSUFFIX="",
)

artifact = env.GetProjectOption("custom_artifact", "program").strip().lower()
if artifact not in ARTIFACTS:
    sys.stderr.write(
        "Error: custom_artifact = %s is not one of %s (env:%s in platformio.ini)\n"
        % (artifact, ", ".join(ARTIFACTS), env["PIOENV"])
    )
    env.Exit(1)
if "test" in env["BUILD_TYPE"]:
    artifact = "program"  # the runner executes $BUILD_DIR/program

progname = env.GetProjectOption("custom_progname", "lib" + env["PIOENV"])

if artifact == "shared":
    # Before BuildProgram: the project's objects are built by a clone of this env.
    env.Append(CCFLAGS=["-fPIC"], LINKFLAGS=["-shared"])
    env.Replace(PROGNAME=progname, PROGSUFFIX=".so")

if artifact == "static":
    env.ProcessProgramDeps()
    env.ProcessCompileDbToolchainOption()
    env.ProcessProjectDeps()
    target = env.StaticLibrary("$BUILD_DIR/" + progname, env["PIOBUILDFILES"])
    env.Replace(PIOMAINPROG=target)
    print("Building in %s mode" % env["BUILD_TYPE"])
else:
    target = env.BuildProgram()

AlwaysBuild(env.Alias("buildprog", target, target))

if artifact == "program":
    env.AddPlatformTarget(
        "exec",
        target,
        env.VerboseAction("$SOURCE $PROGRAM_ARGS", "Executing $SOURCE"),
        "Execute",
    )

Default([target])
