#!/usr/bin/env python3
"""A PyTorch `Dataset` over a dlc store, and a few steps of training a small network on it.

    python examples/python/torch_dataset.py datasets/stores/quickstart/arms/paper

Needs torch, pyarrow and numpy. The cases are read by `load_features.load` (only the files the store's
`manifest.json` lists), standardised with the training split's statistics as DSA-DLC does, and served in the
network's layout: `ego` (1, 7, 8) and `surround` (7, 7, 8) as [channel][stat][feature], `factors` (10,), the
neighbour `mask` (7,) and the class `label` (0 keep, 1 left, 2 right).
"""

import argparse
import os
import sys

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import load_features  # noqa: E402  (the sibling example)


class DlcCases(Dataset):
    """The cases of one split (`train`, `validation`, `test`) of a dlc store, standardised with the training
    split's statistics. Pass `data=` to share one load between the splits."""

    def __init__(self, store, split="train", data=None):
        data = data if data is not None else load_features.load(store)
        std = load_features.standardise(data, fit_on="train")
        rows = np.flatnonzero(data["split"] == split)
        if rows.size == 0:
            raise ValueError(f"{store}: no case in split {split!r}")
        self.case_id = data["case_id"][rows]
        self.ego = torch.from_numpy(std["ego_net"][rows])
        self.surround = torch.from_numpy(std["surround_net"][rows])
        self.factors = torch.from_numpy(std["factors"][rows])
        self.mask = torch.from_numpy(data["mask"][rows])
        self.label = torch.from_numpy(data["label"][rows])

    def __len__(self):
        return len(self.label)

    def __getitem__(self, i):
        return {
            "ego": self.ego[i],
            "surround": self.surround[i],
            "factors": self.factors[i],
            "mask": self.mask[i],
            "label": self.label[i],
        }


class TinyNet(torch.nn.Module):
    """Not DSA-DLC: a linear model over every input, to show the shapes end to end."""

    def __init__(self):
        super().__init__()
        self.linear = torch.nn.Linear(1 * 7 * 8 + 7 * 7 * 8 + 10, 3)

    def forward(self, batch):
        x = torch.cat([batch["ego"].flatten(1), batch["surround"].flatten(1), batch["factors"]], dim=1)
        return self.linear(x)


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store", help="a dlc store folder with features and splits")
    parser.add_argument("--epochs", type=int, default=2)
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    data = load_features.load(args.store)
    train = DlcCases(args.store, "train", data)
    test = DlcCases(args.store, "test", data)
    first = train[0]
    print(f"{len(train)} training and {len(test)} test cases; one case:")
    for k, v in first.items():
        print(f"  {k:9} {tuple(v.shape)} {v.dtype}")
    model = TinyNet()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    for epoch in range(args.epochs):
        total = 0.0
        for batch in DataLoader(train, batch_size=256, shuffle=True):
            opt.zero_grad()
            loss = torch.nn.functional.cross_entropy(model(batch), batch["label"])
            loss.backward()
            opt.step()
            total += loss.item() * len(batch["label"])
        print(f"epoch {epoch + 1}: training loss {total / len(train):.4f}")
    with torch.no_grad():
        correct = sum(int((model(b).argmax(1) == b["label"]).sum()) for b in DataLoader(test, batch_size=1024))
    print(f"test accuracy {correct / len(test):.4f} (a linear model; train DSA-DLC with `dlc train`)")


if __name__ == "__main__":
    main(sys.argv[1:])
