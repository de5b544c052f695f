"""Command line: `python -m hybridmap serve --maps maps/ ...` (see hybridmap.service.cli)."""

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hybridmap", description="hybridmap tools")
    commands = parser.add_subparsers(dest="command", required=True)
    from .service import cli

    serve = commands.add_parser("serve", help="serve published maps over HTTP (localization API and web page)",
                                description=cli.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_arguments(serve)
    args = parser.parse_args(argv)
    return cli.serve(args)


if __name__ == "__main__":
    sys.exit(main())
