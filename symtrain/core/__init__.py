"""Shared vocabulary of every stage: errors, settings that shape the generated code
(:class:`~symtrain.core.options.Structure`), vector layouts, integration schemes as data and
the list of recorded outputs.  Imports nothing from symtrain."""
