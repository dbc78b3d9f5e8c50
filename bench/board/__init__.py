"""A real Nano (or the virtual one): the image under test (`image`), flashing it with avrdude
(`flash`), what the board says it runs (`identity`), and opening it with the auto-reset waited
out, low latency asked for and the round trip timed (`session`)."""
from bench.board.flash import Flashed, flash_image
from bench.board.identity import BoardIdentity, read_identity
from bench.board.image import FirmwareImage, load_image
from bench.board.session import BoardLink, BoardReport, open_board

__all__ = ["BoardIdentity", "BoardLink", "BoardReport", "FirmwareImage", "Flashed", "flash_image", "load_image",
           "open_board", "read_identity"]
