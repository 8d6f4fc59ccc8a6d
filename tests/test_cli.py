"""The `ftlab` command's ground rules: --help, --version, errors exit 2."""
import subprocess
import sys

import ftlab
from ftlab.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "ftlab", *args], capture_output=True, text=True)


def test_version():
    r = run("--version")
    assert r.returncode == 0
    assert r.stdout.strip() == f"ftlab {ftlab.__version__}"


def test_help_lists_commands():
    r = run("--help")
    assert r.returncode == 0
    assert "usage: ftlab" in r.stdout


def test_no_command_is_usage_error(capsys):
    assert main([]) == 2
