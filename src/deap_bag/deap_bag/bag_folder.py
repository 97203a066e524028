"""Which files a bag is: a rosbag2 folder (``metadata.yaml`` and its ``.mcap`` files, several
when the recording was split) or a lone ``.mcap`` file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .bag_metadata import METADATA_FILENAME, MetadataError, read_metadata_file

#: A file of the bag while the writer writes its header; it is renamed to its ``.mcap`` name then.
OPENING_SUFFIX = '.opening'


class BagError(ValueError):
    """The path is not a readable rosbag2 MCAP bag."""


def _file_order(path: Path) -> tuple[str, int, str]:
    """``NAME_2.mcap`` before ``NAME_10.mcap``: a split bag's files in the order they were written."""
    stem, _, index = path.stem.rpartition('_')
    return (stem, int(index), '') if index.isdigit() else (path.stem, -1, path.name)


def _after_the_listed(path: Path, files: list[Path], folder: Path) -> bool:
    """``path`` is ``FOLDER_<i>.mcap`` with ``i`` after every listed ``FOLDER_<j>.mcap``: the next
    file of the same split recording."""
    stem, index, _ = _file_order(path)
    listed = [_file_order(p)[1] for p in files if _file_order(p)[0] == folder.name]
    return stem == folder.name and bool(listed) and index > max(listed)


def resolve_bag(path: Path) -> tuple[Path, list[Path], dict[str, Any] | None, list[str]]:
    """Return (bag folder, .mcap files, metadata.yaml contents, warnings) for a folder or a file.

    A ``metadata.yaml`` that cannot be used is ignored, with a warning, where the folder
    holds ``.mcap`` files; without any it is a BagError.
    """
    if not path.exists():
        raise FileNotFoundError(f'bag {path} does not exist')
    if path.is_file():
        if path.suffix != '.mcap':
            raise BagError(f'{path} is neither a rosbag2 bag folder nor an .mcap file')
        return path.parent, [path], None, []
    warnings: list[str] = []
    in_folder = sorted((p for p in path.glob('*.mcap') if p.is_file()), key=_file_order)
    try:
        meta = read_metadata_file(path)
    except MetadataError as exc:
        if not in_folder:
            raise BagError(f'{exc}, and {path} holds no .mcap file to read instead') from None
        warnings.append(f'{exc}; ignored, reading the .mcap file(s) in the folder instead '
                        f'({", ".join(p.name for p in in_folder)})')
        meta = None
    files: list[Path] = []
    if meta is not None:
        storage = meta['storage_identifier']
        if storage != 'mcap':
            raise BagError(
                f'{path} uses storage {storage!r}; only mcap is read here '
                '(convert with: ros2 bag convert)'
            )
        if meta.get('compression_mode') == 'file':
            raise BagError(f'{path} is compressed per file ({meta.get("compression_format")}); '
                           'decompress it first (ros2 bag decompress)')
        listed = meta.get('relative_file_paths') or []
        files = [path / rel for rel in listed if (path / rel).is_file()]
        absent = [rel for rel in listed if not (path / rel).is_file()]
        if absent:
            warnings.append(f'{path / METADATA_FILENAME} lists {", ".join(absent)}, which '
                            f'{"is" if len(absent) == 1 else "are"} not in the folder')
        # a split recording killed as it opened its next file: that file is not listed yet
        unlisted = [p for p in in_folder if p not in files and _after_the_listed(p, files, path)]
        if files and unlisted:
            warnings.append(f'{path} holds {", ".join(p.name for p in unlisted)}, which '
                            f'{METADATA_FILENAME} does not list (a recording stopped as it split); read as well')
            files += unlisted
    if not files:
        files = in_folder
        if meta is not None and files:
            warnings.append(f'{path / METADATA_FILENAME} lists no .mcap file of the folder; reading '
                            f'{", ".join(p.name for p in files)}')
    if not files:
        raise BagError(f'{path} is not a rosbag2 MCAP bag (no {METADATA_FILENAME} '
                       'listing an .mcap file, and no .mcap file in it)')
    return path, files, meta, warnings
