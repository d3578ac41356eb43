"""The file-format layer: reading mappings safely, locating shipped files, validating values with
dotted keys, and writing output files without destroying data (rules in docs/formats.md)."""

from vsplan.fileformat.reading import read_mapping, shipped_file, shipped_files
from vsplan.fileformat.validators import (
    MAX_MAGNITUDE, boolean, check_format, check_keys, choice, excerpt, integer, join, mapping,
    number, numbers, one_line, sequence, string, unit_vector,
)
from vsplan.fileformat.writing import (
    check_output_file, check_output_folder, make_output_folder, write_bytes, write_text,
)

__all__ = ["MAX_MAGNITUDE", "boolean", "check_format", "check_keys", "check_output_file", "check_output_folder",
           "choice", "excerpt", "integer", "join", "make_output_folder", "mapping", "number", "numbers",
           "one_line", "read_mapping", "sequence", "shipped_file", "shipped_files", "string",
           "unit_vector", "write_bytes", "write_text"]
