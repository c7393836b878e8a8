"""The document of DiffGI Studio without Qt: the project, pure pattern edits, files, autosave."""
