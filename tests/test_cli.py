

def test_every_flag_of_every_command_has_help_text():
    import argparse

    from gripdrive.app.cli import build_parser

    missing = []

    def walk(parser, name):
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for n, sp in a.choices.items():
                    walk(sp, f"{name} {n}")
            elif not a.help and a.dest != "help":
                missing.append(f"{name} {a.option_strings or a.dest}")

    walk(build_parser(), "gripdrive")
    assert not missing, missing
