"""The bodies of primctl's commands, by role: offline (segment, learn, eval, demo), knowledge (kb, generate,
sequence), live (start), bus (replay, record, spy) and models (model, show); common, inputs and errors are what
they share. primctl/cli.py parses the command line and imports the module of the command it runs; nothing here
imports cli.py."""
