"""The arm room (its public face comes with the next commit)."""
