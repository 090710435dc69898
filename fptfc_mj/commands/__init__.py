"""Sub-commands of ``fptfc-mj``: one module each, with ``HELP``, ``add_arguments(parser)``
and ``main(args) -> int``. The CLI discovers them; adding a command touches no other file."""
