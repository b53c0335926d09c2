"""The U-Net's life cycle: the network, its data sets and augmentation, training and evaluation."""
