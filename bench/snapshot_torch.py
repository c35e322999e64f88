"""The Snapshot network in PyTorch (the official architecture and state-dict names), realistic
synthetic inputs shaped like crossloop's benches and the timing loop; shared by the side-by-side
benches."""

import time

import numpy as np
import torch
from torch import nn

SOCIAL_ROWS, SOCIAL_COLS, MAP_ROWS, MAP_COLS, OUT_STEPS = 8, 21, 100, 6, 30


class Block(nn.Module):
    """Post-norm transformer block: x = LN1(q + MHA(q, kv, kv)); out = LN2(x + FF(x))."""

    def __init__(self):
        super().__init__()
        self.multihead_attention = nn.MultiheadAttention(64, 8, batch_first=True)
        self.layer_norm_1 = nn.LayerNorm(64)
        self.feed_forward = nn.Sequential(nn.Linear(64, 256), nn.LeakyReLU(0.01), nn.Linear(256, 64))
        self.layer_norm_2 = nn.LayerNorm(64)

    def forward(self, q, kv, mask):
        attn, _ = self.multihead_attention(q, kv, kv, key_padding_mask=mask, need_weights=False)
        x = self.layer_norm_1(q + attn)
        return self.layer_norm_2(x + self.feed_forward(x))


class Encoder(nn.Module):
    def __init__(self, d_in):
        super().__init__()
        self.pre_transform = nn.Sequential(nn.Linear(d_in, 64), nn.LeakyReLU(0.01))
        self.layer_norm = nn.LayerNorm(64)
        self.attention_layers = nn.ModuleList([Block()])
        self.post_transform = nn.Sequential(nn.LeakyReLU(0.01), nn.Linear(64, 8))
        # Present in the official state dict, never used by the forward pass.
        self.upsample = nn.Sequential(nn.ConvTranspose2d(1, 16, 4), nn.BatchNorm2d(16))

    def embed(self, x):
        return self.layer_norm(self.pre_transform(x))


def up(cin, cout, pad):
    return nn.Sequential(nn.ConvTranspose2d(cin, cout, 4, 2, pad), nn.BatchNorm2d(cout), nn.LeakyReLU(0.01))


def conv(cin, cout, k, pad):
    return nn.Sequential(nn.Conv2d(cin, cout, k, 1, pad), nn.BatchNorm2d(cout), nn.LeakyReLU(0.01))


class Snapshot(nn.Module):
    def __init__(self):
        super().__init__()
        self.scenario_encoder = Encoder(SOCIAL_COLS)
        self.map_encoder = Encoder(MAP_COLS)
        self.scenario_decoder = nn.Sequential(
            up(2, 16, 0), conv(16, 16, 3, 1), conv(16, 16, 3, 1), up(16, 32, 1),
            conv(32, 32, 3, 1), conv(32, 16, 5, 0), conv(16, 8, 3, 1), conv(8, 1, 3, 0),
        )
        self.decoder_post = nn.Linear(30, 2)

    def forward(self, social, map_, social_mask, map_mask):
        se, me = self.scenario_encoder, self.map_encoder
        s = se.embed(social)
        scen = se.post_transform(se.attention_layers[0](s, s, social_mask)).unsqueeze(1)
        m = me.embed(map_)
        mapm = me.post_transform(me.attention_layers[0](s, m, map_mask)).unsqueeze(1)
        y = self.scenario_decoder(torch.cat([mapm, scen], 1)).squeeze(1)
        out = self.decoder_post(y)
        return torch.cat([torch.tanh(out[..., :1]), torch.relu(out[..., 1:])], 2)


def masks(social, map_):
    social_mask = social[..., 0] == 0
    map_mask = map_[..., 0] == 0
    map_mask[:, 0] = False
    return social_mask, map_mask


def inputs(n, rng):
    """Random valid inputs shaped like crossloop's bench: a walking focal, three neighbours, a
    full map matrix."""
    social = np.zeros((n, SOCIAL_ROWS, SOCIAL_COLS), np.float32)
    social[:, 0, 0] = -1.0
    social[:, 0, 2:22:2] = -0.13 * np.arange(10)
    social[:, 1:4, 0] = 0.6
    social[:, 1:4, 1:] = rng.uniform(-15, 15, (n, 3, SOCIAL_COLS - 1))
    map_ = np.zeros((n, MAP_ROWS, MAP_COLS), np.float32)
    map_[:, :, 0] = np.where(np.arange(MAP_ROWS) % 3 == 0, 0.3, -0.9)
    map_[:, :, 1] = rng.uniform(-1, 1, (n, MAP_ROWS))
    map_[:, :, 2:] = rng.uniform(-20, 20, (n, MAP_ROWS, 4))
    return social, map_


def timed(fn, seconds):
    """Calls per second of `fn` over `seconds` (after a warm-up of a quarter of that)."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds / 4:
        fn()
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n / dt
