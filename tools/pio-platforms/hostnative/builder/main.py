"""SCons build script of the `hostnative` development platform (pdfs project).

Builds with the host's gcc from PATH. What it builds is chosen per environment with
custom options in platformio.ini:

  custom_artifact = program   ; an executable `program` (default; `pio run -t exec` runs it)
  custom_artifact = shared    ; a shared library $BUILD_DIR/<custom_progname>.so, compiled -fPIC
  custom_artifact = static    ; a static library $BUILD_DIR/<custom_progname>.a
  custom_progname = libname   ; file name (without suffix) for shared / static
  custom_cc = gcc             ; C compiler (custom_cxx for C++), e.g. clang

`pio test` always builds the test program (artifact forced to `program`), so an
environment whose sources have no main() can still run its unit tests. In the test
program the sources are linked from an archive (see build_test_program): a test may
define its own fake of any function the sources define.
Sources come from build_src_filter (PlatformIO globs them, so new files are picked up).
"""

import os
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
    # -z defs: an unresolved symbol fails the link, not the later dlopen() / ctypes load
    env.Append(CCFLAGS=["-fPIC"], LINKFLAGS=["-shared", "-Wl,-z,defs"])
    env.Replace(PROGNAME=progname, PROGSUFFIX=".so")


def _process_deps():
    """What env.BuildProgram() does before linking: flags, then the project's objects."""
    env.ProcessProgramDeps()
    env.ProcessCompileDbToolchainOption()
    env.ProcessProjectDeps()
    print("Building in %s mode" % env["BUILD_TYPE"])
    return env.Flatten(env["PIOBUILDFILES"])


def build_test_program():
    """The test program: test objects + the project's sources as an archive.

    Linking the sources from an archive (not as loose objects) lets a test program define
    its own version of a function, e.g. a fake of a HAL call: the archive member that
    would define it is then not linked, provided the test needs nothing else from that
    object file. It also keeps a test from needing every module of the sources.
    """
    objects = _process_deps()
    src_dir = os.path.abspath(env.subst("$BUILD_SRC_DIR")) + os.sep
    src_objects = [o for o in objects if o.get_abspath().startswith(src_dir)]
    test_objects = [o for o in objects if not o.get_abspath().startswith(src_dir)]
    if src_objects:
        archive = env.StaticLibrary("$BUILD_DIR/libsources_under_test", src_objects)
        env.Prepend(LIBS=archive)
    if env.get("LIBS"):
        env.Prepend(_LIBFLAGS="-Wl,--start-group ")
        env.Append(_LIBFLAGS=" -Wl,--end-group")
    program = env.Program(env.subst("$PROGPATH"), test_objects)
    env.Replace(PIOMAINPROG=program)
    return program


if "test" in env["BUILD_TYPE"]:
    target = build_test_program()
elif artifact == "static":
    target = env.StaticLibrary("$BUILD_DIR/" + progname, _process_deps())
    env.Replace(PIOMAINPROG=target)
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
