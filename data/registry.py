"""The registry: every real file bvhlab's tests, benchmarks and tutorials read, by name.

Each entry records what a file is, how to check it (sha256 and size), where it comes from and
under which terms. None of these files is committed or shipped with bvhlab: their licences are
unclear or research-only (see each entry), so :func:`bvhlab.data.fetch` downloads them into a
per-user cache, or finds them in an offline mirror named by ``BVHLAB_DATA``.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The repository of the article series, where every file below is stored under ``assets/``.
SERIES_REPOSITORY = "https://github.com/jbikker/bvh_article"
_RAW = "https://raw.githubusercontent.com/jbikker/bvh_article/{commit}/assets/{file}"
#: Used for the two files whose commit could not be looked up here; the checksum still pins them.
UNPINNED = "master"


@dataclass(frozen=True)
class DataFile:
    """One registered file.

    Attributes
    ----------
    name : str
        The short name (``"armadillo"``); the file name (``"armadillo.tri"``) works too.
    file : str
        The file name in the cache, in a mirror and in the source repository.
    sha256 : str
        Hex digest of the file's bytes.
    size : int
        Bytes.
    triangles : int or None
        Triangle count when loaded by :func:`bvhlab.load` (``None`` for images and text).
    licence : str
        The terms as far as they are known; ``"unclear"`` or ``"research-only"`` where they are.
    source : str
        Where the file comes from (a repository page or the original author).
    commit : str
        The source repository's commit the download URL is pinned to (``"master"`` = unpinned).
    articles : tuple of int
        The parts of the series that use it.
    description : str
        What it is.
    """

    name: str
    file: str
    sha256: str
    size: int
    triangles: int | None
    licence: str
    source: str
    commit: str
    articles: tuple[int, ...] = ()
    description: str = ""

    @property
    def url(self) -> str:
        """The download address (raw file in the series repository at :attr:`commit`)."""
        return _RAW.format(commit=self.commit, file=self.file)

    @property
    def is_mesh(self) -> bool:
        return self.triangles is not None


_STANFORD = (
    "research-only (presumably decimated from the Stanford 3D Scanning Repository, whose terms "
    "allow research use; not stated in the source)"
)

FILES: tuple[DataFile, ...] = (
    DataFile(
        "armadillo",
        "armadillo.tri",
        "0e44c055c4e9cd92c1817c0289b2088286aecfb16ec907d97ec27cc05676f8d9",
        2_541_393,
        30_000,
        _STANFORD,
        SERIES_REPOSITORY,
        "4bea5af3c4a386171f46b4f37eb31db32f5cea5d",
        (5, 6),
        "Armadillo, 30,000 triangles, .tri text (nine floats a line)",
    ),
    DataFile(
        "bigben",
        "bigben.tri",
        "8c419766f8000776217797b573bd6c708798e87e9a7c63b6d3c6441203498b73",
        1_761_527,
        20_944,
        "unclear (a Sketchfab model of Westminster's clock tower; author and licence not recorded)",
        SERIES_REPOSITORY,
        "56f69c0131cf86b4e2dc6d06210e5724dabccb2a",
        (4,),
        "Big Ben, 20,944 triangles (8 of zero area), animated in article 4",
    ),
    DataFile(
        "unity",
        "unity.tri",
        "a9a11371faea577c6819a1e72ae1c0d99442303ac44f080110a53458bd986bfb",
        1_114_545,
        12_582,
        "unclear (the series' 'unity vehicle mesh'; origin unknown)",
        SERIES_REPOSITORY,
        "caf2834f6c896e45a7591e807b601777c287b91c",
        (2, 3),
        "Unity vehicle, 12,582 triangles",
    ),
    DataFile(
        "dragon",
        "dragon.obj",
        "eadc918902d5b8fb4021ad1420da336187332a202749535127e72e981ad1d0e7",
        2_259_652,
        19_332,
        "unclear (low-res Stanford Dragon by Sketchfab user Hackmans, see dragon.txt; no licence "
        "recorded; the Stanford scan itself is research-only)",
        SERIES_REPOSITORY,
        "31db07744f1a10787a523227b95278bfab265ce3",
        (9, 10),
        "Stanford Dragon (low-res), 19,332 triangles with uv and normals",
    ),
    DataFile(
        "teapot",
        "teapot.obj",
        "2135dfb46c005448ad3fcd2ca75a31204df91248bbbcb18965838af40df1c234",
        93_587,
        1_024,
        "unclear (Newell's Utah teapot, converted by Deep Exploration; no licence in the file)",
        SERIES_REPOSITORY,
        UNPINNED,
        (7, 8, 9),
        "Utah teapot, 1,024 triangles (32 of zero area) with uv and normals",
    ),
    DataFile(
        "bunny",
        "bunny.obj",
        "ed49d20e4802fe73bcfa8eca0a4e5fb567e703d542e482173bf3dff95cfb31f8",
        183_351,
        4_968,
        _STANFORD,
        SERIES_REPOSITORY,
        "8cad4898390baef14f4baf9d1fa9ad438c9574f0",
        (),
        "Stanford Bunny (decimated), 4,968 triangles, positions only; stored with the series, "
        "used by none of its parts",
    ),
    DataFile(
        "bricks",
        "bricks.png",
        "4d21b22cb53689679d7532572d389182bb2a09ebb3c33edac59b3229ad6df8e2",
        971_537,
        None,
        "unclear (from https://richiepanda.ee/textures/red-bricks-old/, see bricks.txt; no "
        "licence terms)",
        SERIES_REPOSITORY,
        UNPINNED,
        (7, 8),
        "Brick texture, 1024x1024 RGBA PNG",
    ),
    DataFile(
        "dragon-attribution",
        "dragon.txt",
        "18167a589993a61083027edb37d30d98981c105cf71f02bec9fb4d91aa34a204",
        66,
        None,
        "Unlicense (the series repository's own text)",
        SERIES_REPOSITORY,
        "31db07744f1a10787a523227b95278bfab265ce3",
        (),
        "Attribution line of dragon.obj",
    ),
    DataFile(
        "bricks-attribution",
        "bricks.txt",
        "e631059dc3373f976cdb186a919b3ae9fb70a94fb33de0e3a57fcc9119326794",
        66,
        None,
        "Unlicense (the series repository's own text)",
        SERIES_REPOSITORY,
        "6eabc45b83430f85c6622352b299718bc35af26f",
        (),
        "Attribution line of bricks.png",
    ),
)

#: The mesh files, in the order tests and benchmarks list them.
MESH_FILES: tuple[str, ...] = tuple(f.file for f in FILES if f.is_mesh)
