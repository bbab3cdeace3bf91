"""The review web app (SPEC §5): study set-up, server, page and the answers database."""
