"""Host-native development platform for the pdfs project (see builder/main.py)."""

from platformio.public import PlatformBase


class HostnativePlatform(PlatformBase):
    """Uses the host's gcc from PATH; installs no packages."""
