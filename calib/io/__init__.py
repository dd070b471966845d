"""The io room (its public face comes with the next commit)."""
