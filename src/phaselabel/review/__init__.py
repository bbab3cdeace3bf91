"""The review web app (design §5): study set-up, server, page and the answers database."""
