# Arduino framework from Debian's arduino-core-avr for the avr-offline platform.
from os.path import isdir, join

from SCons.Script import DefaultEnvironment

env = DefaultEnvironment()
board = env.BoardConfig()

CORE_ROOT = "/usr/share/arduino/hardware/arduino/avr"
if not isdir(CORE_ROOT):
    raise SystemExit("arduino-core-avr is missing: sudo apt-get install arduino-core-avr gcc-avr avr-libc")

core_dir = join(CORE_ROOT, "cores", board.get("build.core"))
variant_dir = join(CORE_ROOT, "variants", board.get("build.variant"))

env.Append(
    CPPDEFINES=[
        ("ARDUINO", 10807),
        "ARDUINO_ARCH_AVR",
        # Debian's core does not compile with Debian's avr-gcc 5.4 without this (WString.cpp).
        ("DECIMAL_DIG", "__DECIMAL_DIG__"),
    ],
    CPPPATH=[core_dir, variant_dir],
    LIBSOURCE_DIRS=[join(CORE_ROOT, "libraries")],
)

libs = [
    env.BuildLibrary(join("$BUILD_DIR", "FrameworkArduinoVariant"), variant_dir),
    env.BuildLibrary(join("$BUILD_DIR", "FrameworkArduino"), core_dir),
]
env.Prepend(LIBS=libs)
