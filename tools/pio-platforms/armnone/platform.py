"""Bare-metal Cortex-M development platform for the pdfs project (see builder/main.py)."""

from platformio.public import PlatformBase


class ArmnonePlatform(PlatformBase):
    """Uses arm-none-eabi-* from PATH; installs no packages."""

    def is_embedded(self):
        # No uploader package to declare (the tools come from the system), but this is
        # an embedded target: `pio test` must upload and read a port, not run a program.
        return True
