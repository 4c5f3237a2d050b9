"""What rotcli runs on: its stack's versions and what rendering can use (rotcli --version, rotcli doctor)."""
