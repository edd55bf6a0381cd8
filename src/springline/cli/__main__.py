"""`python -m springline.cli` runs the `springline` command."""

from springline.cli.main import app

app(prog_name="springline")
