"""SCons build script of the `armnone` development platform (pdfs project).

Cross-compiles bare-metal Cortex-M firmware with the system arm-none-eabi toolchain
(Debian: gcc-arm-none-eabi + libnewlib-arm-none-eabi). CPU and FPU come from the board
manifest (boards/*.json: build.cpu, build.fpu, build.float_abi); the linker script from
`board_build.ldscript` in platformio.ini. The startup code (vector table, Reset_Handler)
belongs to the project's HAL: this links with -nostartfiles.

Targets:
  (default)  $BUILD_DIR/firmware.elf + firmware.bin (+ .hex, .map); prints RAM and Flash
             use against the board's upload.maximum_ram_size / upload.maximum_size
  size       arm-none-eabi-size -B of the ELF
  upload     flashes with the tool that `upload_protocol` names:
               stlink  -> st-flash, else openocd (interface/stlink.cfg)
               openocd -> openocd (interface/stlink.cfg, or custom_openocd_interface)
               dfu     -> dfu-util (board's upload.dfu_vid_pid)
             `upload_command` in platformio.ini replaces all of this ($SOURCE = firmware.bin).
"""

import os
import shutil
import sys

from SCons.Script import (  # pylint: disable=import-error
    COMMAND_LINE_TARGETS,
    AlwaysBuild,
    Builder,
    Default,
    DefaultEnvironment,
)

env = DefaultEnvironment()
board = env.BoardConfig()

PREFIX = "arm-none-eabi-"

if not shutil.which(PREFIX + "gcc", path=env["ENV"].get("PATH")):
    sys.stderr.write(
        "Error: %sgcc is not on PATH. Install Debian's cross toolchain: "
        "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi "
        "(or run scripts/setup.sh)\n" % PREFIX
    )
    env.Exit(1)

machine_flags = ["-mcpu=%s" % board.get("build.cpu", "cortex-m4"), "-mthumb"]
if board.get("build.fpu", ""):
    machine_flags += [
        "-mfloat-abi=%s" % board.get("build.float_abi", "hard"),
        "-mfpu=%s" % board.get("build.fpu"),
    ]

env.Replace(
    AR=PREFIX + "gcc-ar",
    AS=PREFIX + "gcc",
    CC=PREFIX + "gcc",
    CXX=PREFIX + "g++",
    GDB=PREFIX + "gdb",
    OBJCOPY=PREFIX + "objcopy",
    RANLIB=PREFIX + "gcc-ranlib",
    SIZETOOL=PREFIX + "size",
    ARFLAGS=["rc"],
    # RAM = .data + .bss (+ .noinit); Flash = everything loaded into flash. NOLOAD
    # reservations in flash (the policy storage sector) are deliberately not counted.
    SIZEPROGREGEXP=r"^(?:\.isr_vector|\.text|\.rodata|\.ARM\.extab|\.ARM\.exidx|\.preinit_array|\.init_array|\.fini_array|\.data)\s+(\d+).*",
    SIZEDATAREGEXP=r"^(?:\.data|\.bss|\.noinit)\s+(\d+).*",
    SIZECHECKCMD="$SIZETOOL -A -d $SOURCES",
    SIZEPRINTCMD="$SIZETOOL -B -d $SOURCES",
    PROGNAME="firmware",
    PROGSUFFIX=".elf",
)

env.Append(
    ASFLAGS=list(machine_flags),
    ASPPFLAGS=["-x", "assembler-with-cpp"],
    CCFLAGS=machine_flags + ["-ffunction-sections", "-fdata-sections", "-fno-common"],
    LINKFLAGS=machine_flags
    + [
        "--specs=nano.specs",
        "--specs=nosys.specs",
        "-nostartfiles",
        "-Wl,--gc-sections",
        "-Wl,-Map,${BUILD_DIR}/${PROGNAME}.map",
        "-Wl,--no-warn-rwx-segments",
    ],
    LIBS=["m"],
    BUILDERS=dict(
        ElfToBin=Builder(
            action=env.VerboseAction("$OBJCOPY -O binary $SOURCES $TARGET", "Building $TARGET"),
            suffix=".bin",
        ),
        ElfToHex=Builder(
            action=env.VerboseAction("$OBJCOPY -O ihex $SOURCES $TARGET", "Building $TARGET"),
            suffix=".hex",
        ),
    ),
)

if not board.get("build.ldscript", "") and not env.get("LDSCRIPT_PATH"):
    sys.stderr.write("Error: no linker script: set board_build.ldscript in platformio.ini\n")
    env.Exit(1)

#
# Targets
#
if "nobuild" in COMMAND_LINE_TARGETS:
    target_elf = os.path.join("$BUILD_DIR", "${PROGNAME}.elf")
    target_bin = os.path.join("$BUILD_DIR", "${PROGNAME}.bin")
    target_hex = None
else:
    target_elf = env.BuildProgram()
    target_bin = env.ElfToBin(os.path.join("$BUILD_DIR", "${PROGNAME}"), target_elf)
    target_hex = env.ElfToHex(os.path.join("$BUILD_DIR", "${PROGNAME}"), target_elf)
    env.Depends(target_bin, "checkprogsize")

AlwaysBuild(env.Alias("nobuild", target_bin))
images = [target_bin] + ([target_hex] if target_hex else [])
env.Alias("buildprog", images, images)

AlwaysBuild(
    env.Alias("size", target_elf, env.VerboseAction("$SIZEPRINTCMD", "Calculating size $SOURCE"))
)


def _upload_candidates(protocol, bin_path, elf_path):
    """(tool, command) pairs for a protocol, in order of preference."""
    offset = board.get("upload.offset_address", "0x08000000")
    interface = env.GetProjectOption("custom_openocd_interface", "stlink")
    openocd = (
        "openocd",
        'openocd -f interface/%s.cfg -f target/%s.cfg -c "program {%s} verify reset exit"'
        % (interface, board.get("upload.openocd_target", "stm32f4x"), elf_path),
    )
    table = {
        "stlink": [("st-flash", 'st-flash --reset write "%s" %s' % (bin_path, offset)), openocd],
        "openocd": [openocd],
        "dfu": [
            (
                "dfu-util",
                'dfu-util -d %s -a 0 -s %s:leave -D "%s"'
                % (board.get("upload.dfu_vid_pid", "0483:df11"), offset, bin_path),
            )
        ],
    }
    return table.get(protocol)


INSTALL_HINTS = {
    "st-flash": "apt-get install stlink-tools",
    "openocd": "apt-get install openocd",
    "dfu-util": "apt-get install dfu-util",
}


def upload_action(target, source, env):  # pylint: disable=unused-argument
    bin_path = str(source[0])
    elf_path = os.path.splitext(bin_path)[0] + ".elf"
    if env.GetProjectOption("upload_command", ""):
        cmd = env.subst("$UPLOADCMD", source=source, target=target)
        print("Uploading with upload_command: %s" % cmd)
        return env.Execute(cmd)
    protocol = (env.subst("$UPLOAD_PROTOCOL") or board.get("upload.protocol", "")).strip()
    candidates = _upload_candidates(protocol, bin_path, elf_path)
    if candidates is None:
        sys.stderr.write(
            "Error: upload_protocol = %s is not supported by this platform; use one of "
            "stlink, openocd, dfu, or set upload_command in platformio.ini\n" % (protocol or "(unset)")
        )
        return 1
    for tool, cmd in candidates:
        if shutil.which(tool, path=env["ENV"].get("PATH")):
            print("Uploading with %s (upload_protocol = %s)" % (tool, protocol))
            return env.Execute(cmd)
    tools = ", ".join("%s (%s)" % (t, INSTALL_HINTS.get(t, "install it")) for t, _ in candidates)
    sys.stderr.write(
        "Error: upload_protocol = %s needs one of: %s; none is on PATH. "
        "Install one, or set upload_command in platformio.ini\n" % (protocol, tools)
    )
    return 1


AlwaysBuild(env.Alias("upload", target_bin, [env.VerboseAction(upload_action, "Uploading $SOURCE")]))

Default(images)
